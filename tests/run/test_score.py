"""Scoring a predictions file (npz, mpbench parquet, av2-api challenge parquet): the same metrics as
the runner, av2-api's definitions on the av2 task; bad files named."""

from __future__ import annotations

import math
from pathlib import Path
from typing import ClassVar

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from baselines.constant_velocity import ConstantVelocity
from mpbench.cli import main
from mpbench.core.contract import Prediction
from mpbench.core.errors import MpbenchError
from mpbench.core.task import AV2
from mpbench.data.bulk import LoadOptions
from mpbench.data.evalset import load_eval_set
from mpbench.data.sources import load_source
from mpbench.run.records import RunFile
from mpbench.run.score import score_predictions
from mpbench.run.suites import run_accuracy
from tests.av2_scenarios import av2_submission, write_scenarios
from tests.registry_util import temp_model
from tests.run.test_runner import DATA, SixModes, opts  # noqa: F401 (a fixture)

REAL_AV2 = (
    Path(__file__).resolve().parents[2].parent / "shared" / "data" / "argoverse2" / "scenarios"
)


@pytest.fixture(scope="module")
def cv(opts):  # noqa: F811
    """Constant velocity's predictions for the test scenes, as three arrays, and 6 modes."""
    scenes = load_eval_set(DATA, "test", opts).scenes
    p = ConstantVelocity().predict(scenes)
    ids = np.array([s.scene_id for s in scenes])
    return ids, p.trajectories, p.probabilities


def write_npz(path, ids, t, p, **arrays):
    np.savez(path, scene_id=ids, trajectories=t, probabilities=p, **arrays)
    return path


def long_rows(ids, t, p) -> pd.DataFrame:
    rows = []
    for i, sid in enumerate(ids):
        for m in range(t.shape[1]):
            row = {"scene_id": sid, "mode": m, "probability": p[i, m]}
            row |= {f"x_{j}": t[i, m, j, 0] for j in range(t.shape[2])}
            row |= {f"y_{j}": t[i, m, j, 1] for j in range(t.shape[2])}
            rows.append(row)
    return pd.DataFrame(rows)


def metrics(run, model, k=1):
    return {
        r.metric: r.value
        for r in run.records
        if r.model == model and r.k == k and r.kind == "accuracy"
    }


def test_npz_and_parquet_match_the_runner(tmp_path, opts, cv):  # noqa: F811
    out = tmp_path / "run"
    ran = run_accuracy(["constant_velocity"], data=DATA, out=out, load_options=opts)
    want = metrics(ran, "constant_velocity")
    ids, t, p = cv
    npz = write_npz(tmp_path / "cv_npz.npz", ids[::-1], t[::-1], p[::-1])  # any order
    run = score_predictions(DATA, npz, out=out, load_options=opts)
    df = long_rows(ids, t, p).sample(frac=1.0, random_state=0)  # rows in any order
    df.to_parquet(tmp_path / "cv.parquet")
    run = score_predictions(DATA, tmp_path / "cv.parquet", out=out, name="cv_pq", load_options=opts)
    for name in ("cv_npz", "cv_pq"):
        got = metrics(run, name)
        assert set(got) == set(want)
        for m in want:
            assert got[m] == pytest.approx(want[m], rel=1e-12, nan_ok=True), m
    assert run.models["cv_pq"]["input_kind"] is None and run.models["cv_pq"]["sha1"]
    # the same file again is skipped; another file under a taken name is refused
    assert score_predictions(DATA, npz, out=out, load_options=opts).records == run.records
    write_npz(tmp_path / "other.npz", ids, t + 1, p)
    with pytest.raises(MpbenchError, match="already has a model 'cv_npz' from another file"):
        score_predictions(DATA, tmp_path / "other.npz", out=out, name="cv_npz", load_options=opts)


class Heavy(SixModes):
    """SixModes with the probabilities of the scenes in SCALE multiplied by their factor."""

    SCALE: ClassVar[dict[str, float]] = {}

    def predict(self, scenes, maps=None):
        p = super().predict(scenes, maps)
        scale = np.array([self.SCALE.get(s.scene_id, 1.0) for s in scenes])[:, None]
        return Prediction(p.trajectories, p.probabilities * scale, p.scene_ids)


def test_renormalised_scenes_are_counted(tmp_path, opts, capsys):  # noqa: F811
    """Of the four test scenes, two sum to 3 and one to 1.0005 (within PROBABILITY_SUM_TOL):
    `run` and `score` of the same predictions both count the two, in a record, on stderr and in
    the table's caption; a file that sums to 1 (what `predict` writes) counts none."""
    from mpbench.report.accuracy import accuracy_table

    scenes = load_eval_set(DATA, "test", opts).scenes
    ids = [s.scene_id for s in scenes]
    Heavy.SCALE = {ids[1]: 3.0, ids[3]: 3.0, ids[2]: 1.0005}
    with temp_model("test_heavy", Heavy, modes=6):
        run = run_accuracy(["test_heavy"], data=DATA, out=tmp_path / "run", load_options=opts)
        pred = Heavy().predict(scenes)
    want = "of 2 of 4 scenes do not sum to 1 (off by more than 0.001), scored renormalised: "
    assert f"test_heavy: the probabilities {want}{ids[1]}, {ids[3]}" in capsys.readouterr().err
    ids_a = np.array(ids)
    npz = write_npz(tmp_path / "heavy.npz", ids_a, pred.trajectories, pred.probabilities)
    run = score_predictions(DATA, npz, out=tmp_path / "run", load_options=opts)
    assert f"heavy: the probabilities {want}{ids[1]}, {ids[3]}" in capsys.readouterr().err
    normal = pred.probabilities / pred.probabilities.sum(axis=1, keepdims=True)
    ok = write_npz(tmp_path / "ok.npz", ids_a, pred.trajectories, normal)
    run = score_predictions(DATA, ok, out=tmp_path / "run", load_options=opts)
    assert "do not sum to 1" not in capsys.readouterr().err
    counts = {r.model: r.value for r in run.records if r.metric == "renormalised_scenes"}
    assert counts == {"test_heavy": 2.0, "heavy": 2.0, "ok": 0.0}
    caption = accuracy_table(RunFile.load(tmp_path / "run" / "run.json")).splitlines()[0]
    assert "Probabilities summing off 1 by more than 0.001 were scored renormalised: " in caption
    assert "test_heavy 2 of 4 scenes, heavy 2 of 4 scenes." in caption and " ok " not in caption


def test_six_modes_give_k6(tmp_path, opts, cv):  # noqa: F811
    ids, t, _ = cv
    t6 = np.repeat(t, 6, axis=1) + np.arange(6)[None, :, None, None] * 0.5
    run = score_predictions(
        DATA,
        write_npz(tmp_path / "six.npz", ids, t6, np.ones((len(ids), 6))),
        out=tmp_path,
        load_options=opts,
    )
    k6 = metrics(run, "six", 6)
    assert {"minADE", "minFDE", "brier-minFDE"} <= set(k6)
    assert k6["minFDE"] <= metrics(run, "six")["FDE"]


def _npz_case(case, ids, t, p):
    t, p = t.copy(), p.copy()
    if case == "missing":
        return {"scene_id": ids[1:], "trajectories": t[1:], "probabilities": p[1:]}
    if case == "unknown":
        ids = ids.copy().astype(object)
        ids[0] = "no-such-scene"
        ids = ids.astype(str)
    if case == "duplicate":
        ids = np.array([ids[0], *ids[:-1]])
    if case == "nan":
        t[2, 0, 7, 1] = np.nan
    if case == "inf":
        t[1, 0, 0, 0] = np.inf
    if case == "negative":
        p[3, 0] = -0.5
    if case == "nan_probability":
        p[0, 0] = np.nan
    if case == "points":
        t = t[:, :, :29]
    if case == "shape":
        t = t[:, :, :, :1]
    arrays = {"scene_id": ids, "trajectories": t, "probabilities": p}
    if case == "no_probabilities":
        del arrays["probabilities"]
    if case == "object_ids":
        arrays["scene_id"] = ids.astype(object)
    return arrays


NPZ_CASES = {
    "missing": "misses 1 of the 4 scenes of split test",
    "unknown": "1 scene id\\(s\\) not in split test of synthetic:scenes=40,seed=2: no-such-scene",
    "duplicate": "duplicate scene ids: syn2-test-000000",
    "nan": "NaN or inf in the trajectories of 1 scene\\(s\\): syn2-test-000002",
    "inf": "NaN or inf in the trajectories of 1 scene\\(s\\): syn2-test-000001",
    "negative": "negative probabilities of 1 scene\\(s\\): syn2-test-000003",
    "nan_probability": "NaN or inf probabilities of 1 scene\\(s\\): syn2-test-000000",
    "points": "wrong horizon: 29-step trajectories, but task av1 predicts 30 steps \\(AV1 task",
    "shape": "trajectories must be numbers of shape",
    "no_probabilities": "missing array\\(s\\) probabilities",
    "object_ids": "str array",
}


@pytest.mark.parametrize("case", list(NPZ_CASES))
def test_bad_npz(tmp_path, opts, cv, case):  # noqa: F811
    path = tmp_path / f"{case}.npz"
    np.savez(path, **_npz_case(case, *cv))
    with pytest.raises(MpbenchError, match=NPZ_CASES[case]) as e:
        score_predictions(DATA, path, out=tmp_path / "run", load_options=opts)
    assert str(path) in str(e.value)
    assert not (tmp_path / "run" / "run.json").exists()


PARQUET_CASES = {
    "duplicate_mode": "duplicate \\(scene_id, mode\\) rows for scene\\(s\\) syn2-test-000001",
    "missing_column": "need columns x_0..x_29 and y_0..y_29, got 29 x_ and 30 y_ columns",
    "extra_point": "wrong horizon: 31-step trajectories \\(columns x_0..x_30\\), but task av1",
    "no_mode": "missing column\\(s\\) mode",
    "uneven_modes": "same number of modes",
    "negative": "negative probabilities of 1 scene\\(s\\): syn2-test-000000",
    "missing_scene": "misses 1 of the 4 scenes",
}


@pytest.mark.parametrize("case", list(PARQUET_CASES))
def test_bad_parquet(tmp_path, opts, cv, case):  # noqa: F811
    ids, t, _ = cv
    df = long_rows(ids, np.repeat(t, 2, axis=1), np.ones((len(ids), 2)))
    if case == "duplicate_mode":
        df.loc[df.index[3], "mode"] = 0  # scene 1's second mode becomes a second mode 0
    if case == "missing_column":
        df = df.drop(columns=["x_29"])
    if case == "extra_point":
        df["x_30"] = 0.0
        df["y_30"] = 0.0
    if case == "no_mode":
        df = df.drop(columns=["mode"])
    if case == "uneven_modes":
        df = df.drop(index=df.index[0])
    if case == "negative":
        df.loc[df.index[0], "probability"] = -1.0
    if case == "missing_scene":
        df = df[df.scene_id != ids[0]]
    path = tmp_path / f"{case}.parquet"
    df.to_parquet(path)
    with pytest.raises(MpbenchError, match=PARQUET_CASES[case]) as e:
        score_predictions(DATA, path, out=tmp_path / "run", load_options=opts)
    assert str(path) in str(e.value)


def test_bad_file_kinds(tmp_path, opts):  # noqa: F811
    with pytest.raises(MpbenchError, match="no such file"):
        score_predictions(DATA, tmp_path / "none.npz", out=tmp_path, load_options=opts)
    (tmp_path / "p.json").write_text("{}")
    with pytest.raises(MpbenchError, match=r"give an \.npz or \.parquet"):
        score_predictions(DATA, tmp_path / "p.json", out=tmp_path, load_options=opts)
    (tmp_path / "p.npz").write_bytes(b"not a zip")
    with pytest.raises(MpbenchError, match=r"p\.npz: not an npz file"):
        score_predictions(DATA, tmp_path / "p.npz", out=tmp_path, load_options=opts)
    (tmp_path / "p.parquet").write_bytes(b"not parquet")
    with pytest.raises(MpbenchError, match=r"p\.parquet: not a readable parquet"):
        score_predictions(DATA, tmp_path / "p.parquet", out=tmp_path, load_options=opts)


def test_npz_of_another_horizon(tmp_path, opts, cv):  # noqa: F811
    """A 30-step file scored on the av2 task: one line naming the file, 30 and 60."""
    path = write_npz(tmp_path / "short.npz", *cv)
    with pytest.raises(MpbenchError, match="wrong horizon: 30-step trajectories, but task av2 "):
        score_predictions(DATA, path, out=tmp_path / "run", load_options=opts, task=AV2)


# --- av2-api's challenge parquet ---------------------------------------------------------------

N_AV2, N_AV2_TEST = 6, 1  #: scenarios with a future, and test-split ones without


@pytest.fixture(scope="module")
def av2_data(tmp_path_factory):
    """An av2: source of random scenarios (six with futures, one without), and its scenes."""
    folder = tmp_path_factory.mktemp("av2")
    write_scenarios(folder, N_AV2, seed=5, n_test=N_AV2_TEST)
    data = f"av2:{folder}"
    lo = LoadOptions(cache_dir=tmp_path_factory.mktemp("cache"), progress=False)
    return data, lo, load_source(data, "all", lo).scenes


def _av2_rows(scenes, rng, k=6, horizon=60):
    """(scenario_id, focal track_id, probability, (horizon, 2)) rows: k modes per scenario near
    the truth (scenarios without a future: near the last observed point), Dirichlet
    probabilities."""
    rows = []
    for s in scenes:
        base = s.xy_fut[s.focal, :horizon] if s.has_future else s.xy_obs[s.focal, -1:]
        base = np.broadcast_to(base, (horizon, 2))
        probs = rng.dirichlet(np.ones(k))
        for m in range(k):
            drift = np.cumsum(rng.normal(0.0, 0.15 * (m + 1), (horizon, 2)), axis=0)
            rows.append((s.scene_id, str(s.track_ids[s.focal]), float(probs[m]), base + drift))
    return rows


def _reference_av2(scenario_dir, rows, threshold=2.0):
    """av2-api's definitions, written plainly: the truth read from each scenario parquet's raw
    focal rows (timesteps 50-109), the modes of a scenario sorted by probability, descending;
    per mode ADE = mean of the step distances, FDE = the last one, a miss FDE > 2 m, brier FDE =
    FDE + (1 - p)^2. K=1: the most probable mode; K=6: the mode of minimum FDE, minADE its ADE.
    Means over the scenarios that have a future."""
    by_scenario = {}
    for sid, _, p, xy in rows:
        by_scenario.setdefault(sid, []).append((p, xy))
    sums = {"ADE": 0.0, "FDE": 0.0, "MR1": 0.0, "minADE": 0.0, "minFDE": 0.0, "MR6": 0.0}
    sums["brier-minFDE"] = 0.0
    n = 0
    for path in sorted(scenario_dir.glob("*/scenario_*.parquet")):
        raw = pq.read_table(path).to_pylist()
        focal = raw[0]["focal_track_id"]
        future = sorted(
            (r["timestep"], r["position_x"], r["position_y"])
            for r in raw
            if r["track_id"] == focal and r["timestep"] >= 50
        )
        if not future:
            continue  # a test-split scenario: nothing to score
        n += 1
        truth = [(x, y) for _, x, y in future]
        modes = sorted(by_scenario[raw[0]["scenario_id"]], key=lambda m: -m[0])
        scored = []
        for p, xy in modes:
            dist = [math.dist(xy[t], truth[t]) for t in range(len(truth))]
            scored.append((sum(dist) / len(dist), dist[-1], p))
        ade1, fde1, _ = scored[0]
        best = scored[0]
        for mode in scored[1:6]:
            if mode[1] < best[1]:
                best = mode
        sums["ADE"] += ade1
        sums["FDE"] += fde1
        sums["MR1"] += fde1 > threshold
        sums["minADE"] += best[0]
        sums["minFDE"] += best[1]
        sums["MR6"] += best[1] > threshold
        sums["brier-minFDE"] += best[1] + (1.0 - best[2]) ** 2
    return {k: v / n for k, v in sums.items()}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_av2_submissions_match_av2_definitions(tmp_path, av2_data, seed):
    """Reference: random submissions in av2-api's format, scored by `mpbench score --task av2`,
    agree with `_reference_av2` to 1e-9, metric by metric; the p-metrics are not reported."""
    data, lo, scenes = av2_data
    rows = _av2_rows(scenes, np.random.default_rng(seed))
    np.random.default_rng(seed).shuffle(rows)  # rows in any order
    path = av2_submission(tmp_path / f"sub{seed}.parquet", rows)
    out = tmp_path / "run"
    argv = ["score", "--data", data, "--pred", str(path), "--task", "av2", "--split", "all"]
    argv += ["--out", str(out), "--map", "none", "--cache-dir", str(lo.cache_dir)]
    assert main(argv) == 0
    run = RunFile.load(out)
    assert run.header.task_obj() == AV2 and run.header.n_scenes == N_AV2
    assert run.header.settings["rules"] == "av2"
    assert run.models[path.stem]["format"] == "av2"
    want = _reference_av2(Path(data[4:]), rows)
    k1, k6 = metrics(run, path.stem, 1), metrics(run, path.stem, 6)
    assert set(k6) == {"minADE", "minFDE", "MR", "brier-minFDE", "DAC"}
    for name, got in (("ADE", k1["ADE"]), ("FDE", k1["FDE"]), ("MR1", k1["MR"])):
        assert got == pytest.approx(want[name], abs=1e-9), name
    for name in ("minADE", "minFDE", "brier-minFDE"):
        assert k6[name] == pytest.approx(want[name], abs=1e-9), name
    assert k6["MR"] == pytest.approx(want["MR6"], abs=1e-9)


def _bad_av2(case, scenes):
    """Rows of a valid submission with one fault; the scenario it touches."""
    rows = _av2_rows(scenes, np.random.default_rng(3))
    sid = scenes[1].scene_id
    mine = [i for i, r in enumerate(rows) if r[0] == sid]
    if case == "horizon":
        rows = [(a, b, p, xy[:30]) for a, b, p, xy in rows]
    if case == "sum":
        rows = [(a, b, p * (0.9 if a == sid else 1.0), xy) for a, b, p, xy in rows]
    if case == "missing":
        rows = [r for r in rows if r[0] != sid]
    if case == "duplicate":
        rows += [rows[i] for i in mine]
    if case == "unknown":
        rows = [("no-such-scenario" if a == sid else a, b, p, xy) for a, b, p, xy in rows]
    if case == "non_focal":
        rows = [(a, "999999" if a == sid else b, p, xy) for a, b, p, xy in rows]
    if case == "two_tracks":
        rows += [(a, "999999", p, xy) for a, b, p, xy in (rows[i] for i in mine)]
    if case == "uneven":
        del rows[mine[0]]
    if case == "nan":
        a, b, p, xy = rows[mine[2]]
        rows[mine[2]] = (a, b, p, np.where(np.arange(60)[:, None] == 7, np.nan, xy))
    if case == "negative":
        a, b, p, xy = rows[mine[0]]
        rows[mine[0]] = (a, b, -p, xy)
    return rows, sid


AV2_CASES = {
    "horizon": "wrong horizon: 30-step trajectories in predicted_trajectory_x of scenario\\(s\\) ",
    "sum": "probabilities must sum to 1 per scenario, as the challenge requires \\(np.isclose, "
    "rtol 1e-05, atol 1e-08\\); 1 do not: {sid} \\(the first sums to 0.9\\)",
    "missing": "misses 1 of the 6 scenes of split all",
    "duplicate": "the same row \\(track, probability and trajectory\\) twice in 1 scenario\\(s\\), "
    "given twice\\?: {sid}",
    "unknown": "1 scene id\\(s\\) not in split all of av2:.*: no-such-scenario",
    "non_focal": "not the focal track in 1 scenario\\(s\\): {sid} \\(the first names track "
    "'999999', its focal track is '{focal}'\\)",
    "two_tracks": "several tracks in 1 scenario\\(s\\): {sid}",
    "uneven": "every scenario needs the same number of modes; most have 6, these do not",
    "nan": "NaN, inf or null in trajectories of 1 scenario\\(s\\): {sid}",
    "negative": "negative probabilities of 1 scenario\\(s\\): {sid}",
}


@pytest.mark.parametrize("case", list(AV2_CASES))
def test_bad_av2_submission(tmp_path, av2_data, case):
    """Each fault of an av2-api submission is one line naming the file and the scenario."""
    data, lo, scenes = av2_data
    rows, sid = _bad_av2(case, scenes)
    path = av2_submission(tmp_path / f"{case}.parquet", rows)
    focal = scenes[1].track_ids[scenes[1].focal]
    with pytest.raises(MpbenchError, match=AV2_CASES[case].format(sid=sid, focal=focal)) as e:
        score_predictions(
            data,
            path,
            split="all",
            map_spec="none",
            out=tmp_path / "run",
            load_options=lo,
            task=AV2,
        )
    assert str(path) in str(e.value) and "\n" not in str(e.value)
    assert not (tmp_path / "run" / "run.json").exists()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda df: df.drop(columns=["predicted_trajectory_y"]), "missing column\\(s\\) scene_id"),
        (lambda df: df.assign(predicted_trajectory_x=0.0), "must hold a list of numbers per row"),
        (lambda df: df.assign(probability="high"), "probability a number"),
        (lambda df: df.iloc[:0], "no rows"),
    ],
    ids=["no_y", "not_a_list", "text_probability", "empty"],
)
def test_bad_av2_columns(tmp_path, av2_data, change, message):
    data, lo, scenes = av2_data
    path = av2_submission(tmp_path / "sub.parquet", _av2_rows(scenes, np.random.default_rng(4)))
    change(pd.read_parquet(path)).to_parquet(path)
    with pytest.raises(MpbenchError, match=message) as e:
        score_predictions(data, path, split="all", out=tmp_path, load_options=lo, task=AV2)
    assert str(path) in str(e.value)


@pytest.mark.shared
def test_real_av2_scenarios(tmp_path):
    """Reference: the real scenarios in ../shared, a random submission for all four: the three
    with futures are scored at 60 steps and agree with `_reference_av2`; the test-split one is
    excluded with its reason, noted in the header."""
    if not REAL_AV2.is_dir():
        pytest.skip(f"no Argoverse 2 scenarios under {REAL_AV2}")
    data = f"av2:{REAL_AV2}"
    lo = LoadOptions(cache_dir=tmp_path / "cache", progress=False)
    scenes = load_source(data, "all", lo).scenes
    rows = _av2_rows(scenes, np.random.default_rng(9))
    path = av2_submission(tmp_path / "real.parquet", rows)
    run = score_predictions(
        data, path, split="all", map_spec="none", out=tmp_path / "run", load_options=lo
    )  # the source's own task: av2
    assert run.header.task_obj() == AV2 and run.header.n_scenes == 3
    assert run.header.n_excluded == 1
    assert any("no future (a test split) (1)" in note for note in run.header.notes)
    want = _reference_av2(REAL_AV2, rows)
    k1, k6 = metrics(run, "real", 1), metrics(run, "real", 6)
    assert k1["FDE"] == pytest.approx(want["FDE"], abs=1e-9)
    assert k6["minADE"] == pytest.approx(want["minADE"], abs=1e-9)
    assert k6["brier-minFDE"] == pytest.approx(want["brier-minFDE"], abs=1e-9)
