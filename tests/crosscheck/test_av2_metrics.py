"""mpbench's AV2 metrics (`mpbench.eval.metrics.score` under the av2 rules) against av2-api's
`compute_ade`, `compute_fde`, `compute_is_missed_prediction` and `compute_brier_fde` on random
submissions (seeded), written by av2-api's `ChallengeSubmission.to_parquet` and scored in the
order its `from_parquet` gives (most probable first).

The probabilities of the K modes kept: mpbench renormalises them to sum to 1 over the K
(`mpbench.eval.metrics.rank_modes`), which is `compute_brier_fde(..., normalize=True)`; for a
submission of at most K modes summing to 1 (the challenge's six at K = 6) that is its default,
the probabilities as given, too.
"""

from __future__ import annotations

import numpy as np
import pytest

from mpbench.core.task import AV2
from mpbench.eval.metrics import BRIER_MIN_FDE, MIN_ADE, MIN_FDE, MR, MetricSettings, score
from tests.crosscheck.official import SUBMISSION, official, official_terms, read_submission
from tests.eval.test_metrics import _reference_av2

N_SCENES = 200
STEPS = AV2.horizon  #: 60: what av2-api's ChallengeSubmission accepts
#: The per-scene terms, by one name in mpbench's `Scores` and in `official_terms`.
TERMS = ("ade", "fde", "miss", "brier_fde")


def _random_submission(n_modes: int, seed: int):
    """trajectories (S, M, 60, 2) about a random truth (S, 60, 2) in city-frame coordinates, each
    mode off by a drift growing over the horizon (about half the best modes miss at 2 m), and
    probabilities (S, M) drawn from a flat Dirichlet (summing to 1, no ties)."""
    rng = np.random.default_rng(seed)
    start = rng.uniform(-5000.0, 5000.0, (N_SCENES, 1, 2))
    truth = start + np.cumsum(rng.normal(0.0, 1.0, (N_SCENES, STEPS, 2)), axis=1)
    drift = rng.normal(0.0, 2.5, (N_SCENES, n_modes, 1, 2)) * np.linspace(0, 1, STEPS)[:, None]
    noise = rng.normal(0.0, 0.3, (N_SCENES, n_modes, STEPS, 2))
    return truth[:, None] + drift + noise, rng.dirichlet(np.ones(n_modes), N_SCENES), truth


@pytest.fixture(scope="module", params=[6, 8], ids=["6modes", "8modes"])
def submission(request, tmp_path_factory):
    """(trajectories, probabilities, truth) as drawn, and the trajectories and probabilities
    av2-api reads back from its own challenge parquet of them (most probable first)."""
    challenge = official(SUBMISSION).ChallengeSubmission
    t, p, truth = _random_submission(request.param, seed=request.param)
    ids = [f"scenario-{i:03d}" for i in range(N_SCENES)]
    path = tmp_path_factory.mktemp("sub") / "submission.parquet"
    challenge({sid: (p[i], {"focal": t[i]}) for i, sid in enumerate(ids)}).to_parquet(path)
    back = read_submission(path)
    t_back = np.stack([back[sid][1]["focal"] for sid in ids])
    p_back = np.stack([back[sid][0] for sid in ids])
    assert (np.diff(p_back, axis=1) < 0).all()  # sorted, most probable first
    return t, p, truth, t_back, p_back


def _assert_terms(ours, theirs) -> None:
    for term in TERMS:
        np.testing.assert_allclose(
            getattr(ours, term), theirs[term], rtol=1e-12, atol=1e-12, err_msg=term
        )


@pytest.mark.parametrize("k", [1, 6])
def test_terms_equal_av2_api(submission, k):
    """Per scene and in the mean: minADE, minFDE, the miss and brier-minFDE at K = 1 (the most
    probable mode) and K = 6 (the least FDE of the six most probable), for six modes, as the
    challenge takes, and eight (the six most probable kept): mpbench on the arrays as drawn,
    av2-api on its own reading of the file."""
    t, p, truth, t_back, p_back = submission
    ours = score(t, p, truth, k, MetricSettings.for_task(AV2))
    miss_m = AV2.miss_threshold_m
    theirs = official_terms(t_back, p_back, truth, k, miss_m=miss_m, normalize=True)
    assert ours.n_modes == min(k, t.shape[1])
    _assert_terms(ours, theirs)
    assert 0.05 < theirs["miss"].mean() < 0.95  # both hits and misses are scored
    if k > 1:  # and the best of K is often not the most probable mode
        assert (ours.fde < score(t, p, truth, 1, MetricSettings.for_task(AV2)).fde).mean() > 0.5
    summary = ours.summary()
    names = (MIN_ADE, MIN_FDE, MR, BRIER_MIN_FDE) if k > 1 else ("ADE", "FDE", MR)
    for name, term in zip(names, TERMS, strict=False):
        assert summary[name] == pytest.approx(theirs[term].mean(), rel=1e-12), name
    if k >= t.shape[1]:  # every mode kept: the submitted probabilities as given, too
        _assert_terms(
            ours, official_terms(t_back, p_back, truth, k, miss_m=miss_m, normalize=False)
        )


def test_the_suites_reference_loop_is_av2_apis(submission):
    """tests/eval/test_metrics.py checks mpbench against `_reference_av2`, a plain-Python loop
    written from av2-api's definitions: on 50 random scenes it gives av2-api's own terms."""
    t, p, truth, t_back, p_back = (x[:50] for x in submission)
    for k in (1, 6):
        ref = _reference_av2(t, p, truth, k, AV2.miss_threshold_m)
        theirs = official_terms(
            t_back, p_back, truth, k, miss_m=AV2.miss_threshold_m, normalize=True
        )
        for term in TERMS:
            np.testing.assert_allclose(
                ref[term], theirs[term], rtol=1e-12, atol=1e-12, err_msg=term
            )
