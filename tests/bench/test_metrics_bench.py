"""pytest-benchmark: score 40,000 scenes x 6 modes x 30 steps (the size of the Argoverse 1
validation set, 39,472 scenes) without maps. Every test run measures it briefly (pyproject's
pytest options); with `--benchmark-disable` the body runs once, unmeasured. Nothing asserts on
time."""

from __future__ import annotations

import numpy as np
import pytest

from mpbench.eval.metrics import NAMES_K, score

S, M, T = 40_000, 6, 30


@pytest.fixture(scope="module")
def predictions():
    rng = np.random.default_rng(0)
    truth = np.cumsum(rng.normal(scale=1.0, size=(S, T, 2)), axis=1)
    trajs = truth[:, None] + rng.normal(scale=1.5, size=(S, M, T, 2))
    probs = rng.dirichlet(np.ones(M), size=S)
    return trajs, probs, truth


def test_score_40k_scenes(benchmark, predictions):
    trajs, probs, truth = predictions
    scores = benchmark(score, trajs, probs, truth, 6)
    summary = scores.summary()
    assert len(scores) == S and tuple(summary) == NAMES_K
    assert all(np.isfinite(v) for n, v in summary.items() if n != "DAC")
