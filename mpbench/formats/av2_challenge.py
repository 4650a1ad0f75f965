"""av2-api's challenge submission parquet, read and written: what `mpbench predict` writes for the
av2 task and `mpbench score` reads (told from mpbench's parquet by its columns).

It is what av2-api's `ChallengeSubmission.to_parquet` writes and `from_parquet` reads
(`av2/datasets/motion_forecasting/eval/submission.py`): one row per scenario, track and mode,
columns `scenario_id` (string), `track_id` (string: the scenario's focal track, checked against
the scenes by `mpbench.run.score`), `probability` (double), `predicted_trajectory_x` and
`predicted_trajectory_y` (lists of the task's H doubles, metres, city frame). Each scenario names
one track, has the same number of modes as the others, no row twice, and probabilities summing to
1 as the challenge requires (within `np.isclose`'s default tolerance, as `ChallengeSubmission`
checks). Read, the modes keep the file's order; the metrics sort them by probability (stably, so
ties keep it).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mpbench.core.atomic import atomic_write
from mpbench.core.contract import (
    NEGATIVE_PROBABILITIES,
    NONFINITE_PROBABILITIES,
    NONFINITE_TRAJECTORIES,
    Prediction,
    value_faults,
)
from mpbench.core.errors import MpbenchError
from mpbench.core.log import show_ids
from mpbench.core.task import Task
from mpbench.formats.common import (
    Format,
    PredictionFile,
    common_modes,
    first_ids,
    read_parquet_table,
    wrong_horizon,
)

#: av2-api's SUBMISSION_COL_NAMES, in its order.
AV2_COLUMNS = (
    "scenario_id",
    "track_id",
    "probability",
    "predicted_trajectory_x",
    "predicted_trajectory_y",
)
#: How far a scenario's probabilities may sum from 1: `np.isclose(1, total)`'s defaults, the test
#: av2-api's `ChallengeSubmission` applies (|1 - total| <= atol + rtol * |total|).
PROBABILITY_RTOL, PROBABILITY_ATOL = 1e-5, 1e-8
#: How the reader words each value fault of a file's rows.
ROW_FAULTS = {
    NONFINITE_TRAJECTORIES: "NaN, inf or null in trajectories",
    NONFINITE_PROBABILITIES: "NaN or inf probabilities",
    NEGATIVE_PROBABILITIES: "negative probabilities",
}


def claims(path: Path) -> bool:
    """Whether a parquet file has av2-api's columns (an unreadable one: not)."""
    import pyarrow.parquet as pq

    try:
        names = pq.read_schema(path).names
    except Exception:
        return False  # mpbench's parquet reader names the problem
    return set(AV2_COLUMNS) <= set(names)


def _list_column(path: Path, table, name: str, task: Task, sid: np.ndarray) -> np.ndarray:
    """(N, H) float64 of a list-of-numbers column, its lengths checked against the horizon."""
    import pyarrow as pa
    import pyarrow.compute as pc

    col = table[name].combine_chunks()
    kind = col.type
    lists = (pa.types.is_list, pa.types.is_large_list, pa.types.is_fixed_size_list)
    if not any(is_list(kind) for is_list in lists):
        raise MpbenchError(f"{path}: {name} must hold a list of numbers per row, got {kind}")
    lengths = pc.list_value_length(col).to_numpy(zero_copy_only=False)
    off = lengths != task.horizon
    if off.any():
        found = ", ".join(str(n) for n in sorted(set(lengths[off].tolist()))[:3])
        where = f" in {name} of scenario(s) {show_ids(list(dict.fromkeys(sid[off])))}"
        raise wrong_horizon(path, found, task, where)
    try:  # a null inside a list (pandas writes NaN so) becomes NaN, reported with the others
        flat = pc.list_flatten(col).cast(pa.float64()).to_numpy(zero_copy_only=False)
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError) as e:
        raise MpbenchError(f"{path}: {name} must hold numbers ({e})") from None
    return flat.reshape(len(lengths), task.horizon)


def _rows(path: Path, table, task: Task):
    """The rows' (scenario ids, track ids, probabilities, x (N, H), y (N, H)), each value
    checked."""
    import pyarrow as pa

    nulls = [c for c in AV2_COLUMNS if table[c].null_count]
    if nulls:
        raise MpbenchError(f"{path}: null values in column(s) {', '.join(nulls)}")
    try:
        sid, tid = (
            np.asarray(table[c].cast(pa.string()).to_pylist(), dtype=str)
            for c in ("scenario_id", "track_id")
        )
        p = table["probability"].cast(pa.float64()).to_numpy()
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError) as e:
        raise MpbenchError(
            f"{path}: scenario_id and track_id must be strings, probability a number ({e})"
        ) from None
    x = _list_column(path, table, "predicted_trajectory_x", task, sid)
    y = _list_column(path, table, "predicted_trajectory_y", task, sid)
    for fault, bad in value_faults(np.hstack([x, y]), p[:, None]):
        if bad.any():
            n, ids = first_ids(sid, bad)
            raise MpbenchError(f"{path}: {ROW_FAULTS[fault]} of {n} scenario(s): {ids}")
    return sid, tid, p, x, y


def _check_scenarios(path: Path, rows) -> int:
    """The modes per scenario of the rows (a DataFrame scenario_id, track_id, probability,
    points), once no row is there twice, each scenario names one track and sums to 1."""
    dup = rows.duplicated(keep=False).to_numpy()
    if dup.any():
        n, ids = first_ids(rows["scenario_id"].to_numpy(), dup)
        raise MpbenchError(
            f"{path}: the same row (track, probability and trajectory) twice in {n} "
            f"scenario(s), given twice?: {ids}"
        )
    by = rows.groupby("scenario_id", sort=False)
    tracks = by["track_id"].nunique()
    if (tracks > 1).any():
        many = list(tracks.index[tracks > 1])
        raise MpbenchError(
            f"{path}: several tracks in {len(many)} scenario(s): {show_ids(many)} (the "
            "single-agent challenge scores the focal track only)"
        )
    k = common_modes(path, by.size(), "scenario")
    total = by["probability"].sum()
    off = ~np.isclose(1.0, total.to_numpy(), rtol=PROBABILITY_RTOL, atol=PROBABILITY_ATOL)
    if off.any():
        bad = list(total.index[off])
        raise MpbenchError(
            f"{path}: probabilities must sum to 1 per scenario, as the challenge requires "
            f"(np.isclose, rtol {PROBABILITY_RTOL:g}, atol {PROBABILITY_ATOL:g}); {len(bad)} do "
            f"not: {show_ids(bad)} (the first sums to {total[bad[0]]:.6g})"
        )
    return k


def read(path: Path, task: Task) -> PredictionFile:
    """The submission's scenarios in order of first appearance, every rule checked (module
    docstring)."""
    import pandas as pd

    table = read_parquet_table(path)
    if table.num_rows == 0:
        raise MpbenchError(f"{path}: no rows")
    sid, tid, p, x, y = _rows(path, table, task)
    rows = pd.DataFrame({"scenario_id": sid, "track_id": tid, "probability": p})
    rows["points"] = pd.util.hash_pandas_object(pd.DataFrame(np.hstack([x, y])), index=False)
    k = _check_scenarios(path, rows)
    codes, ids = pd.factorize(sid)  # scenarios in order of first appearance
    order = np.argsort(codes, kind="stable")  # each scenario's rows together, in file order
    t = np.stack([x, y], axis=-1)[order].reshape(len(ids), k, task.horizon, 2)
    return PredictionFile(
        path, FORMAT.name, np.asarray(ids, str), t, p[order].reshape(len(ids), k), tid[order][::k]
    )


def table(pred: Prediction, track_ids: Sequence[str]):
    """The challenge's rows as a pyarrow Table: pred (S, K, H, 2) with the focal track id of each
    scene, track_ids (S,) str."""
    import pyarrow as pa

    t, p = np.asarray(pred.trajectories, np.float64), np.asarray(pred.probabilities, np.float64)
    s, k, h, _ = t.shape
    rows = s * k
    offsets = pa.array(np.arange(0, rows * h + 1, h, dtype=np.int32))

    def trajectory(axis: int):
        return pa.ListArray.from_arrays(offsets, pa.array(t[..., axis].reshape(-1)))

    columns = [
        pa.array(np.repeat(np.asarray(pred.scene_ids, dtype=str), k), pa.string()),
        pa.array(np.repeat(np.asarray(track_ids, dtype=str), k), pa.string()),
        pa.array(p.reshape(-1), pa.float64()),
        trajectory(0),
        trajectory(1),
    ]
    return pa.table(columns, names=list(AV2_COLUMNS))


def write(path: Path, pred: Prediction, track_ids: Sequence[str]) -> Path:
    """The challenge parquet (module docstring), atomically: pred's probabilities must sum to 1."""
    import pyarrow.parquet as pq

    rows = table(pred, track_ids)
    return atomic_write(path, lambda f: pq.write_table(rows, f))


FORMAT = Format(
    "av2",
    "av2-api's challenge submission parquet",
    (".parquet", ".pq"),
    task="av2",
    read=read,
    write=write,
    claims=claims,
    predict_suffix=".parquet",
)
