"""argoverse-api's h5: the rows of generate_forecasting_h5, and a one-line error without h5py."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from mpbench.core.errors import MpbenchError
from mpbench.core.task import AV1
from mpbench.formats.av1_h5 import H5_DATASET, h5_rows
from mpbench.formats.registry import submission_format, write_submission
from tests.formats.common import prediction, top6


def test_h5_layout():
    """By hand, after argoverse-api `generate_forecasting_h5`: rows [id, x, y, p], each mode's 30
    steps in turn, x and y rounded to float32, the sequence id as a number."""
    pred = prediction(s=2, k=2, horizon=30, ids=["2645", "17"])
    rows = h5_rows(pred)
    assert rows.shape == (2 * 2 * 30, 4) and rows.dtype == np.float64
    np.testing.assert_array_equal(rows[:60, 0], 2645.0)
    np.testing.assert_array_equal(rows[60:, 0], 17.0)
    np.testing.assert_array_equal(rows[30:60, 1], pred.trajectories[0, 1, :, 0].astype(np.float32))
    np.testing.assert_array_equal(rows[31, 2], np.float32(pred.trajectories[0, 1, 1, 1]))
    np.testing.assert_array_equal(rows[30:60, 3], pred.probabilities[0, 1])
    with pytest.raises(MpbenchError, match="integer ids; 1 scene id\\(s\\) are not integers"):
        h5_rows(prediction(s=2, k=1, horizon=30, ids=["12", "syn-3"]))


def test_h5_file(tmp_path):
    """The h5 written with h5py (skipped without it): one gzip dataset of the rows."""
    h5py = pytest.importorskip("h5py")
    pred = prediction(s=2, k=8, horizon=30, ids=["1", "2"])
    path = tmp_path / "sub.h5"
    assert write_submission(path, pred, None, AV1) == "h5"
    with h5py.File(path, "r") as f:
        assert list(f) == [H5_DATASET]
        data = f[H5_DATASET]
        assert data.compression == "gzip" and data.shape == (2 * 6 * 30, 4)
        want_t, want_p = top6(pred)
        np.testing.assert_allclose(data[:, 3].reshape(2, 6, 30)[:, :, 0], want_p, rtol=1e-15)
        np.testing.assert_array_equal(
            data[:, 1].reshape(2, 6, 30), want_t[..., 0].astype(np.float32)
        )


def test_h5_without_h5py(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "h5py", None)  # import h5py now raises ImportError
    with pytest.raises(MpbenchError, match="needs h5py, which is not installed") as e:
        submission_format(tmp_path / "sub.h5", AV1)
    assert str(tmp_path / "sub.h5") in str(e.value) and "\n" not in str(e.value)
