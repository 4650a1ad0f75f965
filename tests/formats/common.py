"""Helpers of the format tests: a prediction of random walks, and its top six by hand."""

from __future__ import annotations

import numpy as np

from mpbench.core.contract import Prediction


def prediction(s=3, k=8, horizon=60, seed=0, ids=None) -> Prediction:
    """k modes of random walks from city-frame points, probabilities of any scale; with six or
    more modes, a tie at the top of scene 0 and mode 7 of scene 1 among its six most probable."""
    rng = np.random.default_rng(seed)
    start = rng.uniform(-4000, 4000, (s, 1, 1, 2))
    t = start + np.cumsum(rng.normal(size=(s, k, horizon, 2)), axis=2)
    p = rng.uniform(0.5, 3.0, (s, k))
    if k > 5:
        p[0, 2] = p[0, 5] = p[0].max() + 1  # a tie for the top: the earlier mode comes first
        p[1, k - 1] = p[1].max() + 1  # the model's last mode, written first
    return Prediction(t, p, tuple(ids or (f"scene-{i}" for i in range(s))))


def top6(pred: Prediction):
    """By hand: each scene's six most probable modes, most probable first (a tie in the model's
    order: Python's sort is stable), probabilities divided by their sum."""
    keep = [sorted(range(len(p)), key=lambda j: -p[j])[:6] for p in pred.probabilities]
    t = np.stack([pred.trajectories[i, k] for i, k in enumerate(keep)])
    p = np.stack(
        [pred.probabilities[i, k] / pred.probabilities[i, k].sum() for i, k in enumerate(keep)]
    )
    return t, p
