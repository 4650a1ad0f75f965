"""The Argoverse 1 and 2 metrics against hand-computed cases and plain-Python loop
re-implementations.

Each test's docstring says where its expected numbers come from: "by hand" (worked in comments)
or "reference" (`_reference` below, written from the official definitions in argoverse-api
`eval_forecasting.get_displacement_errors_and_miss_rate`, one scene and one mode at a time;
`_reference_av2`, from av2-api's per-mode `compute_ade`, `compute_fde`,
`compute_is_missed_prediction` and `compute_brier_fde` with the leaderboard's aggregation).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpbench.core.task import AV1, AV2, parse_task
from mpbench.eval import metrics
from mpbench.eval.metrics import (
    BRIER_MIN_FDE,
    DAC,
    LOW_PROB_THRESHOLD,
    MIN_ADE,
    MIN_FDE,
    MR,
    NAMES_K,
    NAMES_K1,
    NAMES_K_NO_P,
    P_MIN_ADE,
    P_MIN_FDE,
    P_MR,
    MetricSettings,
    score,
    top_k,
)
from mpbench.maps.raster import DrivableMap

LN_FLOOR = -math.log(0.05)  # 2.995732...


def _reference(trajs, probs, truth, k, threshold=2.0, floor=0.05):
    """Official Argoverse 1 metrics, per scene in plain Python: stable descending sort by
    probability, keep the first k, renormalise, min-FDE mode (strict <, first wins), minADE its
    ADE, p-terms with min(-ln p, -ln floor), p-MR 1 on a miss else 1 - p, brier (1 - p)^2."""
    out = {n: [] for n in ("ade", "fde", "miss", "p_ade", "p_fde", "p_miss", "brier_fde")}
    for s in range(len(trajs)):
        p = [float(x) for x in probs[s]]
        order = sorted(range(len(p)), key=lambda j: -p[j])  # Python's sort is stable
        order = order[: min(k, len(p))]
        kept = [p[j] for j in order]
        kept = [x / sum(kept) for x in kept]
        best, best_fde = 0, math.inf
        for j, m in enumerate(order):
            fde = math.dist(trajs[s][m][-1], truth[s][-1])
            if fde < best_fde:
                best, best_fde = j, fde
        m = order[best]
        n = len(truth[s])
        ade = sum(math.dist(trajs[s][m][t], truth[s][t]) for t in range(n)) / n
        pb = kept[best]
        out["ade"].append(ade)
        out["fde"].append(best_fde)
        out["miss"].append(float(best_fde > threshold))
        out["p_ade"].append(ade + min(-math.log(pb) if pb > 0 else math.inf, -math.log(floor)))
        out["p_fde"].append(best_fde + min(-math.log(pb) if pb > 0 else math.inf, -math.log(floor)))
        out["p_miss"].append(1.0 if best_fde > threshold else 1.0 - pb)
        out["brier_fde"].append(best_fde + (1.0 - pb) ** 2)
    return out


def _reference_av2(trajs, probs, truth, k, threshold=2.0):
    """av2-api's definitions, per scene and mode in plain Python, on the submission of k modes a
    prediction makes: its modes sorted by probability, descending, the first k kept, their
    probabilities divided by their sum (a submission sums to 1); each kept mode's ADE (mean
    distance over the steps), FDE (the last step's), miss (FDE > threshold) and brier FDE
    (FDE + (1 - p)^2, p as submitted); the one of minimum FDE (first wins a tie) scored."""
    out = {n: [] for n in ("ade", "fde", "miss", "brier_fde")}
    for s in range(len(trajs)):
        given = [float(x) for x in probs[s]]
        order = sorted(range(len(given)), key=lambda j: -given[j])[: min(k, len(given))]
        total = sum(given[m] for m in order)
        p = {m: given[m] / total for m in order}
        n = len(truth[s])
        per_mode = []
        for m in order:
            dist = [math.dist(trajs[s][m][t], truth[s][t]) for t in range(n)]
            per_mode.append((sum(dist) / n, dist[-1], p[m]))
        best = 0
        for j in range(1, len(per_mode)):
            if per_mode[j][1] < per_mode[best][1]:
                best = j
        ade, fde, pb = per_mode[best]
        out["ade"].append(ade)
        out["fde"].append(fde)
        out["miss"].append(float(fde > threshold))
        out["brier_fde"].append(fde + (1.0 - pb) ** 2)
    return out


def _line(n=3):
    """Truth (1, n, 2): x = 1..n metres along +x, y = 0."""
    return np.stack([np.arange(1.0, n + 1), np.zeros(n)], axis=-1)[None]


# --- straight lines and 3-4-5 triangles ------------------------------------------------------


def test_constant_offset_345():
    """By hand: a mode offset by (3, 4) from the truth at every step is 5 m off everywhere:
    ADE = FDE = 5, a miss (5 > 2); one mode so p = 1: p-terms add -ln 1 = 0, brier adds 0."""
    truth = _line()
    trajs = (truth + np.array([3.0, 4.0]))[:, None]
    sc = score(trajs, [[1.0]], truth, k=1)
    assert sc.ade[0] == pytest.approx(5.0) and sc.fde[0] == pytest.approx(5.0)
    assert sc.miss[0] == 1.0 and sc.n_modes == 1
    want = {"ADE": 5.0, "FDE": 5.0, "MR": 1.0, DAC: math.nan}
    assert sc.summary() == pytest.approx(want, nan_ok=True)


def test_growing_offset_two_modes():
    """By hand: truth x = 1, 2, 3. Mode A is off by (0,0), (0,0), (6,8): distances 0, 0, 10, so
    ADE 10/3, FDE 10. Mode B is off by (3,4) throughout: ADE = FDE = 5. Min FDE is B (5 < 10)."""
    truth = _line()
    a = truth[0] + [[0, 0], [0, 0], [6, 8]]
    b = truth[0] + [3, 4]
    sc = score(np.stack([a, b])[None], [[0.5, 0.5]], truth, k=2)
    assert sc.ade[0] == pytest.approx(5.0) and sc.fde[0] == pytest.approx(5.0)
    sc_a = score(a[None, None], [[1.0]], truth, k=1)
    assert sc_a.ade[0] == pytest.approx(10 / 3) and sc_a.fde[0] == pytest.approx(10.0)


def test_single_mode_with_k6():
    """By hand: one mode, K = 6: it is scored alone with p = 1 (renormalised from 0.3): p-minADE
    = minADE + min(-ln 1, -ln 0.05) = minADE; p-MR = 1 - 1 = 0 (not a miss); brier adds 0.
    The mode is off by (0.6, 0.8) = 1 m everywhere. Names are the K > 1 ones."""
    truth = _line()
    sc = score((truth + np.array([0.6, 0.8]))[:, None], [[0.3]], truth, k=6)
    assert sc.n_modes == 1 and sc.k == 6
    got = sc.summary()
    assert tuple(got) == NAMES_K
    expect = {MIN_ADE: 1, MIN_FDE: 1, MR: 0, P_MIN_ADE: 1, P_MIN_FDE: 1, P_MR: 0, BRIER_MIN_FDE: 1}
    assert {n: got[n] for n in expect} == pytest.approx(expect)


def test_k1_of_6_takes_most_probable():
    """By hand: six modes, mode j off by (3j, 4j) (5j m); probabilities make mode 4 the most
    probable, so K = 1 scores mode 4 only: ADE = FDE = 20, even though mode 0 is perfect."""
    truth = _line()
    trajs = np.stack([truth[0] + [3 * j, 4 * j] for j in range(6)])[None]
    probs = [[0.1, 0.1, 0.1, 0.1, 0.5, 0.1]]
    sc = score(trajs, probs, truth, k=1)
    assert sc.ade[0] == pytest.approx(20.0) and sc.fde[0] == pytest.approx(20.0)
    assert tuple(sc.summary()) == NAMES_K1
    assert score(trajs, probs, truth, k=6).fde[0] == pytest.approx(0.0)


# --- ordering, ties and normalisation --------------------------------------------------------


def test_probability_ties_keep_model_order():
    """By hand: p = [0.25, 0.5, 0.25, 0]; the stable descending sort is [1, 0, 2, 3] (0 before 2),
    so K = 2 keeps modes 1 and 0 with p renormalised [2/3, 1/3]; mode 2 (perfect) is dropped."""
    truth = _line()
    trajs = np.stack([truth[0] + [0, 1], truth[0] + [0, 3], truth[0], truth[0]])[None]
    probs = [[0.25, 0.5, 0.25, 0.0]]
    kept, p = top_k(trajs, probs, 2)
    np.testing.assert_array_equal(kept[0], trajs[0, [1, 0]])
    np.testing.assert_allclose(p, [[2 / 3, 1 / 3]])
    sc = score(trajs, probs, truth, k=2)
    assert sc.fde[0] == pytest.approx(1.0)  # mode 0's 1 m, not mode 2's 0
    assert sc.p_fde[0] == pytest.approx(1.0 - math.log(1 / 3))


def test_fde_tie_first_in_sorted_order_wins():
    """By hand: both modes end 5 m off. Mode 0 is off by (0,0), (0,0), (3,4): ADE 5/3; mode 1 by
    (3,4) throughout: ADE 5. With p = [0.3, 0.7] the sorted order is [1, 0] and mode 1 wins the
    tie: minADE 5, p = 0.7. With p = [0.7, 0.3] mode 0 wins: minADE 5/3, p = 0.7."""
    truth = _line()
    m0 = truth[0] + [[0, 0], [0, 0], [3, 4]]
    m1 = truth[0] + [3, 4]
    trajs = np.stack([m0, m1])[None]
    sc = score(trajs, [[0.3, 0.7]], truth, k=2)
    assert sc.ade[0] == pytest.approx(5.0)
    assert sc.p_ade[0] == pytest.approx(5.0 - math.log(0.7))
    sc = score(trajs, [[0.7, 0.3]], truth, k=2)
    assert sc.ade[0] == pytest.approx(5 / 3)
    assert sc.p_ade[0] == pytest.approx(5 / 3 - math.log(0.7))


def test_unnormalised_probabilities():
    """By hand: [2, 1, 1] -> [0.5, 0.25, 0.25]; K = 2 -> [2, 1] -> [2/3, 1/3]. The scale of the
    probabilities does not change any score."""
    trajs = np.zeros((1, 3, 2, 2))
    np.testing.assert_allclose(top_k(trajs, [[2, 1, 1]], 3)[1], [[0.5, 0.25, 0.25]])
    np.testing.assert_allclose(top_k(trajs, [[2, 1, 1]], 2)[1], [[2 / 3, 1 / 3]])
    np.testing.assert_allclose(top_k(trajs, [[1e308, 1e308, 0]], 3)[1], [[0.5, 0.5, 0]])
    rng = np.random.default_rng(1)
    truth = rng.normal(size=(4, 5, 2))
    trajs = truth[:, None] + rng.normal(size=(4, 3, 5, 2))
    probs = rng.random((4, 3))
    a, b = score(trajs, probs, truth, 2).summary(), score(trajs, probs * 37, truth, 2).summary()
    assert a == pytest.approx(b, nan_ok=True)


def test_all_zero_probabilities_are_uniform():
    """By hand: all zero -> the given order, uniform: K = 3 gives [1/3] * 3, K = 2 modes 0 and 1
    at [1/2, 1/2]. The min-FDE mode (1, 1 m off) then has p = 1/2: p-minFDE = 1 + ln 2."""
    truth = _line()
    trajs = np.stack([truth[0] + [0, 2], truth[0] + [0, 1], truth[0]])[None]
    kept, p = top_k(trajs, [[0, 0, 0]], 2)
    np.testing.assert_array_equal(kept[0], trajs[0, :2])
    np.testing.assert_allclose(p, [[0.5, 0.5]])
    np.testing.assert_allclose(top_k(trajs, [[0, 0, 0]], 3)[1], [[1 / 3] * 3])
    sc = score(trajs, [[0, 0, 0]], truth, k=2)
    assert sc.fde[0] == pytest.approx(1.0)
    assert sc.p_fde[0] == pytest.approx(1.0 + math.log(2))


# --- the probability-weighted terms ----------------------------------------------------------


def test_p_floor():
    """By hand: the best mode (1 m off: (0.6, 0.8)) has p = 0.01 < 0.05, so p-minADE adds
    -ln 0.05 = 2.9957, not -ln 0.01 = 4.6052; with p = 0.5 it adds -ln 0.5 = 0.6931. Its p-MR
    term is 1 - p (not a miss). A custom floor of 0.2 adds -ln 0.2 = 1.6094 at p = 0.01."""
    truth = _line()
    trajs = np.stack([truth[0] + [0.6, 0.8], truth[0] + [30, 40]])[None]
    low = score(trajs, [[0.01, 0.99]], truth, k=2)
    assert low.p_ade[0] == pytest.approx(1.0 + LN_FLOOR)
    assert low.p_fde[0] == pytest.approx(1.0 + 2.995732274)
    assert low.p_miss[0] == pytest.approx(0.99)
    half = score(trajs, [[0.5, 0.5]], truth, k=2)
    assert half.p_ade[0] == pytest.approx(1.0 + 0.693147181)
    assert half.p_miss[0] == pytest.approx(0.5)
    custom = score(trajs, [[0.01, 0.99]], truth, k=2, settings=MetricSettings(p_floor=0.2))
    assert custom.p_ade[0] == pytest.approx(1.0 + 1.609437912)
    assert LOW_PROB_THRESHOLD == 0.05


def test_zero_probability_selected_mode():
    """By hand: the best mode has p = 0 (the other 1): -ln 0 = inf, so the floor's 2.9957 is
    added; p-MR 1 - 0 = 1; brier adds (1 - 0)^2 = 1. No warning, no inf."""
    truth = _line()
    trajs = np.stack([truth[0], truth[0] + [30, 40]])[None]
    sc = score(trajs, [[0.0, 1.0]], truth, k=2)
    assert sc.p_fde[0] == pytest.approx(LN_FLOOR)
    assert sc.p_miss[0] == 1.0 and sc.brier_fde[0] == pytest.approx(1.0)


def test_miss_threshold_is_strict():
    """By hand: an end 2.0 m off exactly ((2, 0), exact in floating point) is not a miss: MR 0,
    p-MR 1 - p = 0.4 at p = 0.6; 2.001 m is a miss: MR 1, p-MR 1. A 3 m threshold: 2.001 is not."""
    truth = _line(2)
    other = truth[0] + [30, 40]
    at = np.stack([truth[0] + [[0, 0], [2.0, 0]], other])[None]
    over = np.stack([truth[0] + [[0, 0], [2.001, 0]], other])[None]
    sc = score(at, [[0.6, 0.4]], truth, k=2)
    assert sc.fde[0] == 2.0 and sc.miss[0] == 0.0 and sc.p_miss[0] == pytest.approx(0.4)
    sc = score(over, [[0.6, 0.4]], truth, k=2)
    assert sc.miss[0] == 1.0 and sc.p_miss[0] == 1.0
    wide = MetricSettings(miss_threshold_m=3.0)
    assert score(over, [[0.6, 0.4]], truth, k=2, settings=wide).miss[0] == 0.0


def test_brier():
    """By hand: scene 0's best mode ends 5 m off ((3, 4)) with p = 0.7: brier-minFDE =
    5 + 0.3^2 = 5.09; scene 1's best ends 1 m off ((0.6, 0.8)) with p = [1, 0] -> 1: 1 + 0 = 1.
    Mean (5.09 + 1) / 2 = 3.045."""
    truth = np.concatenate([_line(), _line()])
    far = truth[0] + [300, 400]
    trajs = np.stack([np.stack([truth[0] + [3, 4], far]), np.stack([truth[1] + [0.6, 0.8], far])])
    sc = score(trajs, [[0.7, 0.3], [1.0, 0.0]], truth, k=2)
    np.testing.assert_allclose(sc.brier_fde, [5.09, 1.0])
    assert sc.summary()[BRIER_MIN_FDE] == pytest.approx(3.045)


def test_criteria_disagree():
    """By hand: truth (1,0), (2,0). Mode A is off by (0,0) then (3,4): distances 0, 5, ADE 2.5,
    FDE 5. Mode B is off by (6,8) then (0,1): 10, 1, ADE 5.5, FDE 1. p = [0.6, 0.4].
    "fde" (official) picks B: minADE 5.5, minFDE 1, no miss, p = 0.4.
    "ade" picks A: minADE 2.5, minFDE 5, a miss, p = 0.6.
    "independent": minADE 2.5 (A, p 0.6), minFDE 1 (B, p 0.4), no miss."""
    truth = _line(2)
    a = truth[0] + [[0, 0], [3, 4]]
    b = truth[0] + [[6, 8], [0, 1]]
    trajs, probs = np.stack([a, b])[None], [[0.6, 0.4]]
    ln6, ln4 = -math.log(0.6), -math.log(0.4)
    expect = {
        "fde": (5.5, 1, 0, 5.5 + ln4, 1 + ln4, 0.6, 1 + 0.36),
        "ade": (2.5, 5, 1, 2.5 + ln6, 5 + ln6, 1.0, 5 + 0.16),
        "independent": (2.5, 1, 0, 2.5 + ln6, 1 + ln4, 0.6, 1 + 0.36),
    }
    for criterion, want in expect.items():
        sc = score(trajs, probs, truth, k=2, settings=MetricSettings(min_criterion=criterion))
        got = (sc.ade, sc.fde, sc.miss, sc.p_ade, sc.p_fde, sc.p_miss, sc.brier_fde)
        assert [float(x[0]) for x in got] == pytest.approx(want), criterion


@pytest.mark.parametrize("chunk", [2048, 7], ids=["one-block", "blocks-of-7"])
def test_matches_reference_loop(chunk, monkeypatch):
    """Reference: random scenes with coarse probabilities (many ties, zeros) and duplicated modes
    (FDE ties), K = 1, 3, 6, 8, against `_reference`, term by term; also with the distance
    computation cut into blocks that do not divide the scene count."""
    monkeypatch.setattr(metrics, "_CHUNK", chunk)
    rng = np.random.default_rng(7)
    s, m, t = 60, 6, 8
    truth = np.cumsum(rng.normal(size=(s, t, 2)), axis=1)
    trajs = truth[:, None] + rng.normal(scale=1.5, size=(s, m, t, 2))
    trajs[::3, 3] = trajs[::3, 1]  # identical modes: an FDE tie, broken by probability order
    probs = rng.integers(0, 3, size=(s, m)).astype(float) / 10
    probs[probs.sum(axis=1) == 0, 0] = 0.1
    for k in (1, 3, 6, 8):
        want = _reference(trajs.tolist(), probs, truth.tolist(), k)
        sc = score(trajs, probs, truth, k)
        for name, values in want.items():
            np.testing.assert_allclose(getattr(sc, name), values, 1e-12, 1e-12, err_msg=name)


@pytest.mark.parametrize("modes", [6, 9])
def test_av2_matches_reference_loop(modes):
    """Reference: random scenes of 60 steps scored under the av2 rules against `_reference_av2`,
    term by term, at K = 1 and 6, with six modes (a submission) and with nine (more than the
    leaderboard's K: scored as the six-mode submission they make, renormalised over the six)."""
    rng = np.random.default_rng(11)
    s, t = 40, 60
    truth = np.cumsum(rng.normal(size=(s, t, 2)), axis=1)
    trajs = truth[:, None] + rng.normal(scale=2.0, size=(s, modes, t, 2))
    probs = rng.dirichlet(np.ones(modes), size=s)
    settings = MetricSettings.for_task(AV2)
    for k in AV2.ks:
        want = _reference_av2(trajs.tolist(), probs, truth.tolist(), k)
        sc = score(trajs, probs, truth, k, settings)
        for name, values in want.items():
            np.testing.assert_allclose(getattr(sc, name), values, 1e-12, 1e-12, err_msg=name)


def test_av2_and_av1_renormalise_the_kept_modes_alike():
    """By hand: three modes, p = [0.5, 0.3, 0.2]; K = 2 keeps modes 0 and 1. The best is mode 1
    (on the truth: FDE 0). Both rules renormalise over the kept (the two-mode submission they
    make sums to 1): p = 0.3 / 0.8 = 0.375, brier (1 - 0.375)^2 = 0.390625, and the two-mode
    submission itself scores the same. With K = 3 both use 0.3: brier 0.49."""
    truth = _line()
    trajs = np.stack([truth[0] + [0, 5], truth[0], truth[0] + [0, 9]])[None]
    probs = [[0.5, 0.3, 0.2]]
    for rules in (MetricSettings.for_task(AV1), MetricSettings.for_task(AV2)):
        assert score(trajs, probs, truth, 2, rules).brier_fde[0] == pytest.approx(0.390625)
        sub_t, sub_p = top_k(trajs, probs, 2)
        assert score(sub_t, sub_p, truth, 2, rules).brier_fde[0] == pytest.approx(0.390625)
        assert score(trajs, probs, truth, 3, rules).brier_fde[0] == pytest.approx(0.49)
        # the scale of the probabilities does not matter
        scaled = np.array(probs) * 7
        assert score(trajs, scaled, truth, 2, rules).brier_fde[0] == pytest.approx(0.390625)


def test_settings_for_task():
    """By hand: av1 -> argoverse-api's rules (the defaults, with p-metrics), av2 -> av2-api's
    (no p-metrics); a task of its own horizon is scored by AV1's rules; overrides win."""
    assert MetricSettings.for_task(AV1) == MetricSettings()
    av2 = MetricSettings.for_task(AV2)
    assert av2.rules == "av2" and not av2.rule_set.p_metrics
    assert (av2.miss_threshold_m, av2.min_criterion) == (2.0, "fde")
    assert MetricSettings.for_task(parse_task("obs=10,horizon=40")).rules == "av1"
    custom = MetricSettings.for_task(AV2, miss_threshold_m=3.0, min_criterion="ade")
    assert (custom.miss_threshold_m, custom.min_criterion, custom.rules) == (3.0, "ade", "av2")
    assert av2.names(1) == NAMES_K1 and av2.names(6) == NAMES_K_NO_P
    truth = _line()
    sc = score((truth + np.array([0.6, 0.8]))[:, None].repeat(2, 1), [[0.5, 0.5]], truth, 6, av2)
    assert tuple(sc.summary()) == NAMES_K_NO_P
    assert sc.summary()[BRIER_MIN_FDE] == pytest.approx(1.25)  # 1 m + (1 - 0.5)^2
    with pytest.raises(ValueError, match="rules must be one of av1, av2"):
        MetricSettings(rules="waymo")


def test_float32_trajectories():
    """Reference: float32 predictions are scored in float64 against float64 truth."""
    truth = _line()
    trajs = (truth + np.array([3.0, 4.0]))[:, None].astype(np.float32)
    assert score(trajs, [[1.0]], truth, k=1).fde.dtype == np.float64


# --- drivable area compliance ----------------------------------------------------------------


def _strip_map():
    """A 10 x 10 m map at 1 m per pixel, drivable only where 0 <= y < 2 (raster rows 0 and 1)."""
    m = DrivableMap.empty("TEST", (0.0, 0.0, 10.0, 10.0), 1.0)
    m.raster[0:2, :] = True
    return m


def test_dac_with_map_and_none():
    """By hand: scene 0 has two modes: one along y = 0.5 (all drivable), one that ends at y = 5
    (not): DAC 1/2. Scene 1 has no map: NaN, and left out of the mean. Scene 2 (another map
    object, all drivable) has one mode leaving the raster (x = 12): 1/2. Mean (0.5 + 0.5) / 2."""
    xs = np.array([0.5, 1.5, 2.5])
    inside = np.stack([xs, np.full(3, 0.5)], axis=-1)
    leaves_road = inside + np.array([[0, 0], [0, 0], [0, 4.5]])
    leaves_map = inside + np.array([[0, 0], [0, 0], [9.5, 0]])
    trajs = np.stack([np.stack([inside, leaves_road])] * 2 + [np.stack([inside, leaves_map])])
    everywhere = DrivableMap.empty("TEST", (0.0, 0.0, 10.0, 10.0), 1.0)
    everywhere.raster[:] = True
    sc = score(trajs, np.ones((3, 2)), trajs[:, 0], k=2, maps=[_strip_map(), None, everywhere])
    np.testing.assert_array_equal(sc.dac, [0.5, np.nan, 0.5])
    assert sc.summary()[DAC] == pytest.approx(0.5)
    assert math.isnan(score(trajs, np.ones((3, 2)), trajs[:, 0], k=2).summary()[DAC])
    sc = score(trajs, np.ones((3, 2)), trajs[:, 0], k=2, maps=[None, None, None])
    assert np.isnan(sc.dac).all() and math.isnan(sc.summary()[DAC])


def test_dac_shared_map_object():
    """By hand: one map object shared by three scenes (looked up together): modes inside, off
    road, inside -> per scene 1, 0, 1 with K = 1."""
    xs = np.array([0.5, 1.5])
    inside = np.stack([xs, np.full(2, 1.5)], axis=-1)
    off = inside + np.array([0, 3])
    trajs = np.stack([inside, off, inside])[:, None]
    road = _strip_map()
    sc = score(trajs, np.ones((3, 1)), trajs[:, 0], k=1, maps=[road] * 3)
    np.testing.assert_array_equal(sc.dac, [1.0, 0.0, 1.0])


def test_dac_scores_the_most_probable_modes():
    """By hand: modes [off road, on road], p = [0.1, 0.9]. K = 1 scores the most probable (mode
    1, on the truth: FDE 0) for DAC too: 1, whatever the model's order (swapped: the same). K = 2
    of three modes [off, on, on] with p = [0.1, 0.5, 0.4] keeps modes 1 and 2: DAC 1, not the
    first two as given (1/2)."""
    xs = np.array([0.5, 1.5])
    on = np.stack([xs, np.full(2, 0.5)], axis=-1)
    off = on + np.array([0, 5])
    trajs = np.stack([off, on])[None]
    sc = score(trajs, [[0.1, 0.9]], on[None], k=1, maps=[_strip_map()])
    assert sc.fde[0] == 0.0 and sc.dac[0] == 1.0
    swapped = score(trajs[:, ::-1], [[0.9, 0.1]], on[None], k=1, maps=[_strip_map()])
    assert swapped.dac[0] == 1.0
    three = np.stack([off, on, on])[None]
    assert score(three, [[0.1, 0.5, 0.4]], on[None], k=2, maps=[_strip_map()]).dac[0] == 1.0
    assert score(three, [[0.1, 0.5, 0.4]], on[None], k=3, maps=[_strip_map()]).dac[0] == 2 / 3


# --- bad input -------------------------------------------------------------------------------


def _ok():
    truth = _line()
    return np.repeat(truth[:, None], 3, axis=1), np.full((1, 3), 1 / 3), truth


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda t, p, g: (t, p * [[1, -1, 1]], g), "non-negative"),
        (lambda t, p, g: (t, p * [[1, np.nan, 1]], g), "probabilities have NaN or inf"),
        (lambda t, p, g: (t, p * [[1, np.inf, 1]], g), "probabilities have NaN or inf"),
        (lambda t, p, g: (t * np.where(np.arange(3) == 1, np.nan, 1)[:, None], p, g), "traject"),
        (lambda t, p, g: (t + np.inf, p, g), "trajectories have NaN or inf"),
        (lambda t, p, g: (t, g, g), "probabilities must have shape"),
        (lambda t, p, g: (t, np.ones((1, 4)), g), "probabilities must have shape"),
        (lambda t, p, g: (t[0], p, g), "trajectories must have shape"),
        (lambda t, p, g: (np.zeros((1, 3, 3, 3)), p, g), "trajectories must have shape"),
        (lambda t, p, g: (t[:, :0], p[:, :0], g), "at least one"),
        (lambda t, p, g: (t, p, g[:, :2]), "truth must have shape"),
        (lambda t, p, g: (t, p, g * [np.nan, 1]), "fully observed"),
        (lambda t, p, g: (t.astype(str), p, g), "real numbers"),
    ],
)
def test_bad_inputs(change, message):
    """Each fault raises a one-line ValueError naming it."""
    t, p, g = change(*_ok())
    with pytest.raises(ValueError, match=message) as err:
        score(t, p, g, k=2)
    assert "\n" not in str(err.value)


def test_top_k_bad_inputs():
    t, p, _ = _ok()
    with pytest.raises(ValueError, match="non-negative"):
        top_k(t, -p, 1)
    with pytest.raises(ValueError, match="k must be"):
        top_k(t, p, 0)


@pytest.mark.parametrize("k", [0, -1, 1.5, True, "2"])
def test_bad_k(k):
    t, p, g = _ok()
    with pytest.raises(ValueError, match="k must be an integer >= 1"):
        score(t, p, g, k=k)


def test_bad_settings_and_maps():
    with pytest.raises(ValueError, match=r"min_criterion must be one of 'fde', 'independent'"):
        MetricSettings(min_criterion="minade")
    with pytest.raises(ValueError, match="miss_threshold_m must be positive"):
        MetricSettings(miss_threshold_m=0.0)
    with pytest.raises(ValueError, match="p_floor"):
        MetricSettings(p_floor=0.0)
    t, p, g = _ok()
    with pytest.raises(ValueError, match="one entry"):
        score(t, p, g, k=1, maps=[None, None])
