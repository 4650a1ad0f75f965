"""mpbench's npz: what `predict` writes is what `score` reads."""

from __future__ import annotations

import numpy as np

from mpbench.core.task import AV1, parse_task
from mpbench.formats.registry import read_predictions, write_submission
from tests.formats.common import prediction, top6


def test_npz_round_trip(tmp_path):
    """By hand: the npz is what `mpbench score` reads, the top six renormalised, exact."""
    pred = prediction(horizon=30)
    path = tmp_path / "sub.npz"
    assert write_submission(path, pred, None, AV1) == "npz"
    back = read_predictions(path, AV1)
    want_t, want_p = top6(pred)
    assert tuple(back.scene_ids) == pred.scene_ids
    np.testing.assert_array_equal(back.trajectories, want_t)
    np.testing.assert_allclose(back.probabilities, want_p, rtol=1e-15)
    other = parse_task("obs=10,horizon=12")  # npz serves any task
    assert write_submission(tmp_path / "o.npz", prediction(horizon=12), None, other) == "npz"
