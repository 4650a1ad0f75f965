"""mpbench's own parquet, read by `mpbench score` and written by `write` (a helper for making
such files; `mpbench predict` writes av2-api's parquet for .parquet, `mpbench.formats.registry`).

One row per scene and mode (long format), columns: `scene_id` string, `mode` int (unique per
scene; orders the modes), `probability` double, `x_0` ... `x_{H-1}` and `y_0` ... `y_{H-1}`
double, city frame, metres, H the task's horizon. Every scene has the same number of modes K.
Probabilities are non-negative, of any scale (the metrics renormalise them).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mpbench.core.atomic import atomic_write
from mpbench.core.contract import Prediction
from mpbench.core.errors import MpbenchError
from mpbench.core.log import show_ids
from mpbench.core.task import Task
from mpbench.formats.av2_challenge import AV2_COLUMNS
from mpbench.formats.common import (
    Format,
    PredictionFile,
    common_modes,
    read_parquet_table,
    wrong_horizon,
)

LONG_COLUMNS = ("scene_id", "mode", "probability")  #: besides x_i and y_i


def _horizon_columns(path: Path, cols: set[str], task: Task) -> None:
    """MpbenchError unless the columns are x_0..x_{H-1} and y_0..y_{H-1}, H the task's."""
    xs = sorted(int(c[2:]) for c in cols if c.startswith("x_") and c[2:].isdigit())
    ys = sorted(int(c[2:]) for c in cols if c.startswith("y_") and c[2:].isdigit())
    h = task.horizon
    if xs != ys or xs != list(range(len(xs))):
        raise MpbenchError(
            f"{path}: need columns x_0..x_{h - 1} and y_0..y_{h - 1}, got {len(xs)} x_ and "
            f"{len(ys)} y_ columns with gaps or unpaired"
        )
    if len(xs) != h:
        raise wrong_horizon(path, len(xs), task, f" (columns x_0..x_{len(xs) - 1})")


def read(path: Path, task: Task) -> PredictionFile:
    """The scenes' modes in `mode` order, the columns checked against `task`."""
    df = read_parquet_table(path).to_pandas()
    cols = set(df.columns)
    missing = [c for c in LONG_COLUMNS if c not in cols]
    if missing:
        raise MpbenchError(
            f"{path}: missing column(s) {', '.join(missing)} (mpbench's parquet has "
            f"{', '.join(LONG_COLUMNS)}, x_i, y_i; av2-api's has {', '.join(AV2_COLUMNS)})"
        )
    _horizon_columns(path, cols, task)
    h = task.horizon
    if df.empty:
        raise MpbenchError(f"{path}: no rows")
    df["scene_id"] = df["scene_id"].astype(str)
    dup = df.duplicated(["scene_id", "mode"], keep=False)
    if dup.any():
        raise MpbenchError(
            f"{path}: duplicate (scene_id, mode) rows for scene(s) "
            f"{show_ids(list(dict.fromkeys(df.loc[dup, 'scene_id'])))}"
        )
    df = df.sort_values(["scene_id", "mode"], kind="stable")
    counts = df.groupby("scene_id", sort=False).size()
    k = common_modes(path, counts, "scene")
    ids = np.asarray(counts.index, dtype=str)
    try:
        x = df[[f"x_{i}" for i in range(h)]].to_numpy(np.float64)
        y = df[[f"y_{i}" for i in range(h)]].to_numpy(np.float64)
        p = df["probability"].to_numpy(np.float64)
    except (TypeError, ValueError) as e:
        raise MpbenchError(f"{path}: points and probability must be numbers ({e})") from None
    t = np.stack([x, y], axis=-1).reshape(len(ids), k, h, 2)
    return PredictionFile(path, FORMAT.name, ids, t, p.reshape(len(ids), k))


def write(path: Path, pred: Prediction, track_ids: Sequence[str] | None = None) -> Path:
    """`pred` as one row per scene and mode, modes numbered in their order, atomically; the file
    holds no track ids."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    t, p = np.asarray(pred.trajectories, np.float64), np.asarray(pred.probabilities, np.float64)
    s, k, h, _ = t.shape
    rows = t.reshape(s * k, h, 2)
    columns = {
        "scene_id": pa.array(np.repeat(np.asarray(pred.scene_ids, dtype=str), k), pa.string()),
        "mode": pa.array(np.tile(np.arange(k, dtype=np.int64), s)),
        "probability": pa.array(p.reshape(-1), pa.float64()),
    }
    columns |= {f"x_{i}": pa.array(rows[:, i, 0]) for i in range(h)}
    columns |= {f"y_{i}": pa.array(rows[:, i, 1]) for i in range(h)}
    table = pa.table(columns)
    return atomic_write(path, lambda f: pq.write_table(table, f))


FORMAT = Format(
    "parquet", "mpbench's parquet", (".parquet", ".pq"), task=None, read=read, write=write
)
