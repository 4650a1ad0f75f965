"""Submission writers: the files read back as their own tools read them; the format follows the
suffix and the task; bad requests are one line naming --out."""

from __future__ import annotations

import sys

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from mpbench.core.contract import Prediction
from mpbench.core.errors import MpbenchError
from mpbench.core.task import AV1, AV2, parse_task
from mpbench.formats.read import read_predictions
from mpbench.formats.write import (
    AV2_COLUMNS,
    H5_DATASET,
    h5_rows,
    submission_format,
    write_submission,
)


def _prediction(s=3, k=8, horizon=60, seed=0, ids=None) -> Prediction:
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


def _top6(pred: Prediction):
    """By hand: each scene's six most probable modes, most probable first (a tie in the model's
    order: Python's sort is stable), probabilities divided by their sum."""
    keep = [sorted(range(len(p)), key=lambda j: -p[j])[:6] for p in pred.probabilities]
    t = np.stack([pred.trajectories[i, k] for i, k in enumerate(keep)])
    p = np.stack(
        [pred.probabilities[i, k] / pred.probabilities[i, k].sum() for i, k in enumerate(keep)]
    )
    return t, p


def test_av2_parquet_reads_as_av2_api_reads_it(tmp_path):
    """By hand: the six most probable of eight modes, renormalised, most probable first, one row
    per (scenario, focal track, mode), the columns and types of av2-api's SUBMISSION_COL_NAMES;
    read back as `from_parquet` does (pandas, grouped by scenario, lists stacked), exact."""
    pred = _prediction()
    tracks = ["11", "22", "33"]
    path = tmp_path / "sub.parquet"
    assert write_submission(path, pred, tracks, AV2) == "av2"
    table = pq.read_table(path)
    assert tuple(table.column_names) == AV2_COLUMNS
    kinds = [table.schema.field(c).type for c in AV2_COLUMNS]
    assert all(pa.types.is_string(k) for k in kinds[:2]) and pa.types.is_float64(kinds[2])
    assert all(pa.types.is_list(k) and pa.types.is_float64(k.value_type) for k in kinds[3:])
    df = pd.read_parquet(path)
    assert len(df) == 3 * 6
    want_t, want_p = _top6(pred)
    for i, (sid, rows) in enumerate(df.groupby("scenario_id", sort=False)):
        assert sid == pred.scene_ids[i] and set(rows["track_id"]) == {tracks[i]}
        xy = np.stack(
            [np.stack(rows["predicted_trajectory_x"]), np.stack(rows["predicted_trajectory_y"])],
            axis=-1,
        )
        np.testing.assert_array_equal(xy, want_t[i])
        np.testing.assert_allclose(rows["probability"].to_numpy(), want_p[i], rtol=1e-15)
        assert np.isclose(1.0, rows["probability"].sum())


def test_npz_round_trip(tmp_path):
    """By hand: the npz is what `mpbench score` reads, the top six renormalised, exact."""
    pred = _prediction(horizon=30)
    path = tmp_path / "sub.npz"
    assert write_submission(path, pred, None, AV1) == "npz"
    back = read_predictions(path, AV1)
    want_t, want_p = _top6(pred)
    assert tuple(back.scene_ids) == pred.scene_ids
    np.testing.assert_array_equal(back.trajectories, want_t)
    np.testing.assert_allclose(back.probabilities, want_p, rtol=1e-15)
    other = parse_task("obs=10,horizon=12")  # npz serves any task
    assert write_submission(tmp_path / "o.npz", _prediction(horizon=12), None, other) == "npz"


def test_h5_layout():
    """By hand, after argoverse-api `generate_forecasting_h5`: rows [id, x, y, p], each mode's 30
    steps in turn, x and y rounded to float32, the sequence id as a number."""
    pred = _prediction(s=2, k=2, horizon=30, ids=["2645", "17"])
    rows = h5_rows(pred)
    assert rows.shape == (2 * 2 * 30, 4) and rows.dtype == np.float64
    np.testing.assert_array_equal(rows[:60, 0], 2645.0)
    np.testing.assert_array_equal(rows[60:, 0], 17.0)
    np.testing.assert_array_equal(rows[30:60, 1], pred.trajectories[0, 1, :, 0].astype(np.float32))
    np.testing.assert_array_equal(rows[31, 2], np.float32(pred.trajectories[0, 1, 1, 1]))
    np.testing.assert_array_equal(rows[30:60, 3], pred.probabilities[0, 1])
    with pytest.raises(MpbenchError, match="integer ids; 1 scene id\\(s\\) are not integers"):
        h5_rows(_prediction(s=2, k=1, horizon=30, ids=["12", "syn-3"]))


def test_h5_file(tmp_path):
    """The h5 written with h5py (skipped without it): one gzip dataset of the rows."""
    h5py = pytest.importorskip("h5py")
    pred = _prediction(s=2, k=8, horizon=30, ids=["1", "2"])
    path = tmp_path / "sub.h5"
    assert write_submission(path, pred, None, AV1) == "h5"
    with h5py.File(path, "r") as f:
        assert list(f) == [H5_DATASET]
        data = f[H5_DATASET]
        assert data.compression == "gzip" and data.shape == (2 * 6 * 30, 4)
        want_t, want_p = _top6(pred)
        np.testing.assert_allclose(data[:, 3].reshape(2, 6, 30)[:, :, 0], want_p, rtol=1e-15)
        np.testing.assert_array_equal(
            data[:, 1].reshape(2, 6, 30), want_t[..., 0].astype(np.float32)
        )


def test_h5_without_h5py(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "h5py", None)  # import h5py now raises ImportError
    with pytest.raises(MpbenchError, match="needs h5py, which is not installed") as e:
        submission_format(tmp_path / "sub.h5", AV1)
    assert str(tmp_path / "sub.h5") in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize(
    ("name", "task", "message"),
    [
        ("sub.parquet", AV1, "challenge submission parquet is for the av2 task, not av1"),
        ("sub.h5", AV2, "argoverse-api's h5 is for the av1 task, not av2"),
        ("sub.csv", AV2, "give a file ending in .npz .*, .parquet .*, .h5"),
    ],
)
def test_format_for_the_task(tmp_path, name, task, message):
    with pytest.raises(MpbenchError, match=message) as e:
        submission_format(tmp_path / name, task)
    assert str(e.value).startswith(f"--out {tmp_path / name}: ")
    assert submission_format(tmp_path / "ok.npz", task) == "npz"
