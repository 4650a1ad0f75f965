"""mpbench's parquet: `write` gives the rows `read` (and `score`) take back, exactly."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq

from mpbench.core.task import parse_task
from mpbench.formats.mpbench_parquet import LONG_COLUMNS, write
from mpbench.formats.registry import read_predictions
from tests.formats.common import prediction


def test_write_then_read_is_exact(tmp_path):
    """By hand: one row per scene and mode, x_i and y_i columns; read back in mode order, the
    probabilities as given (any scale), for any task."""
    task = parse_task("obs=10,horizon=12")
    pred = prediction(s=3, k=4, horizon=12)
    path = write(tmp_path / "p.parquet", pred)
    names = pq.read_table(path).column_names
    assert tuple(names[:3]) == LONG_COLUMNS and names[3:] == [
        *(f"x_{i}" for i in range(12)),
        *(f"y_{i}" for i in range(12)),
    ]
    back = read_predictions(path, task)
    assert back.fmt == "parquet" and tuple(back.scene_ids) == pred.scene_ids
    np.testing.assert_array_equal(back.trajectories, pred.trajectories)
    np.testing.assert_array_equal(back.probabilities, pred.probabilities)
