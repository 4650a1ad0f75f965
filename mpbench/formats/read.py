"""Reading a predictions file made elsewhere, for `mpbench score`: three formats, one checked
result (`PredictionFile`). City frame, metres, H = the task's horizon (AV1: 30, AV2: 60 steps at
10 Hz, the seconds after the last observed step).

- **npz** (`numpy.savez`), three arrays (what `mpbench predict` writes, `mpbench.formats.write`):
  `scene_id` (S,) str (integers are read as their decimal strings),
  `trajectories` (S, K, H, 2) float, x then y,
  `probabilities` (S, K) float, non-negative (normalised by the metrics, all zero: uniform;
  scenes off 1 are counted and said, `mpbench.eval.scoring.renormalised_note`).
- **mpbench parquet**, one row per scene and mode (long format), columns:
  `scene_id` string, `mode` int (unique per scene; orders the modes), `probability` double,
  `x_0` ... `x_{H-1}` and `y_0` ... `y_{H-1}` double. Every scene has the same number of modes K.
- **av2-api's challenge parquet** (recognised by its columns `scenario_id`, `track_id`,
  `probability`, `predicted_trajectory_x`, `predicted_trajectory_y`; `mpbench.formats.write`): one
  row per scenario, track and mode, the trajectories lists of H numbers. Each scenario names one
  track (the focal one, checked against the scenes by `mpbench.run.score`), has the same number
  of modes as the others, no row twice, and probabilities summing to 1 as the challenge requires
  (within `np.isclose`'s default tolerance, as av2-api's `ChallengeSubmission` checks). The modes
  keep the file's order; the metrics sort them by probability (stably, so ties keep it).

Every problem is one line naming the file, the problem and the first scene ids: a wrong horizon
(the steps found and the task's), duplicates, NaN or inf, negative probabilities.
"""

from __future__ import annotations

import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mpbench.core.errors import MpbenchError
from mpbench.core.log import show_ids
from mpbench.core.task import Task
from mpbench.formats.write import AV2_COLUMNS, NPZ_ARRAYS, PROBABILITY_ATOL, PROBABILITY_RTOL

LONG_COLUMNS = ("scene_id", "mode", "probability")  #: mpbench's parquet, besides x_i and y_i
PARQUET_SUFFIXES = (".parquet", ".pq")


@dataclass(frozen=True)
class PredictionFile:
    """A predictions file's contents, checked for shape, horizon, duplicates and values."""

    path: Path
    fmt: str  #: "npz", "parquet" (mpbench's) or "av2" (av2-api's challenge parquet)
    scene_ids: np.ndarray  #: (S,) str
    trajectories: np.ndarray  #: (S, K, H, 2) float64, metres, city frame
    probabilities: np.ndarray  #: (S, K) float64, non-negative
    track_ids: np.ndarray | None = None  #: (S,) str: the track each scenario's rows name (av2)


def _wrong_horizon(path: Path, found, task: Task, where: str = "") -> MpbenchError:
    return MpbenchError(
        f"{path}: wrong horizon: {found}-step trajectories{where}, but task {task.name} predicts "
        f"{task.horizon} steps ({task.caption()})"
    )


def _read_npz(path: Path, task: Task) -> PredictionFile:
    unreadable = (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error)
    if not zipfile.is_zipfile(path):
        raise MpbenchError(f"{path}: not an npz file (numpy.savez writes a zip archive)")
    try:
        z = np.load(path, allow_pickle=False)
    except unreadable as e:
        raise MpbenchError(f"{path}: not a readable npz file ({e})") from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise MpbenchError(f"{path}: not an npz archive (a single .npy array?)")
    with z:
        missing = [k for k in NPZ_ARRAYS if k not in z.files]
        if missing:
            raise MpbenchError(
                f"{path}: missing array(s) {', '.join(missing)} (has: {', '.join(z.files)})"
            )
        try:
            ids, t, p = (z[k] for k in NPZ_ARRAYS)
        except ValueError as e:  # object arrays need pickle, which is never allowed
            raise MpbenchError(f"{path}: {e} (save scene_id as a str array, not objects)") from None
        except unreadable as e:
            raise MpbenchError(f"{path}: not a readable npz file ({e})") from None
    if ids.ndim != 1 or ids.dtype.kind not in "USiu":
        raise MpbenchError(f"{path}: scene_id must be a 1-d str array, got {ids.dtype} {ids.shape}")
    ids = ids.astype(str)
    if t.ndim != 4 or t.shape[0] != len(ids) or t.shape[3] != 2 or t.dtype.kind not in "fiu":
        raise MpbenchError(
            f"{path}: trajectories must be numbers of shape (S={len(ids)}, K, {task.horizon}, 2), "
            f"got {t.dtype} {t.shape}"
        )
    if t.shape[2] != task.horizon:
        raise _wrong_horizon(path, t.shape[2], task)
    if p.shape != t.shape[:2] or p.dtype.kind not in "fiu":
        raise MpbenchError(
            f"{path}: probabilities must be numbers of shape (S, K) = {t.shape[:2]}, "
            f"got {p.dtype} {p.shape}"
        )
    return PredictionFile(path, "npz", ids, t.astype(np.float64), p.astype(np.float64))


def _read_long(path: Path, table, task: Task) -> PredictionFile:
    """mpbench's own parquet: one row per scene and mode, x_i / y_i columns."""
    df = table.to_pandas()
    cols = set(df.columns)
    missing = [c for c in LONG_COLUMNS if c not in cols]
    if missing:
        raise MpbenchError(
            f"{path}: missing column(s) {', '.join(missing)} (mpbench's parquet has "
            f"{', '.join(LONG_COLUMNS)}, x_i, y_i; av2-api's has {', '.join(AV2_COLUMNS)})"
        )
    xs = sorted(int(c[2:]) for c in cols if c.startswith("x_") and c[2:].isdigit())
    ys = sorted(int(c[2:]) for c in cols if c.startswith("y_") and c[2:].isdigit())
    h = task.horizon
    if xs != ys or xs != list(range(len(xs))):
        raise MpbenchError(
            f"{path}: need columns x_0..x_{h - 1} and y_0..y_{h - 1}, got {len(xs)} x_ and "
            f"{len(ys)} y_ columns with gaps or unpaired"
        )
    if len(xs) != h:
        raise _wrong_horizon(path, len(xs), task, f" (columns x_0..x_{len(xs) - 1})")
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
    k = _common_modes(path, counts, "scene")
    ids = np.asarray(counts.index, dtype=str)
    try:
        x = df[[f"x_{i}" for i in range(h)]].to_numpy(np.float64)
        y = df[[f"y_{i}" for i in range(h)]].to_numpy(np.float64)
        p = df["probability"].to_numpy(np.float64)
    except (TypeError, ValueError) as e:
        raise MpbenchError(f"{path}: points and probability must be numbers ({e})") from None
    t = np.stack([x, y], axis=-1).reshape(len(ids), k, h, 2)
    return PredictionFile(path, "parquet", ids, t, p.reshape(len(ids), k))


def _common_modes(path: Path, counts, what: str) -> int:
    """The one row count per scene in `counts` (a pandas Series id -> rows), else an error."""
    if counts.nunique() == 1:
        return int(counts.iloc[0])
    k = int(counts.mode().iloc[0])
    odd = list(counts.index[counts != k])
    raise MpbenchError(
        f"{path}: every {what} needs the same number of modes; most have {k}, these do not "
        f"(one given twice has twice the rows): {show_ids(odd)}"
    )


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
        raise _wrong_horizon(path, found, task, where)
    try:  # a null inside a list (pandas writes NaN so) becomes NaN, reported with the others
        flat = pc.list_flatten(col).cast(pa.float64()).to_numpy(zero_copy_only=False)
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError) as e:
        raise MpbenchError(f"{path}: {name} must hold numbers ({e})") from None
    return flat.reshape(len(lengths), task.horizon)


def _first_ids(sid: np.ndarray, bad: np.ndarray) -> tuple[int, str]:
    ids = list(dict.fromkeys(sid[bad]))
    return len(ids), show_ids(ids)


def _read_av2(path: Path, table, task: Task) -> PredictionFile:
    """av2-api's challenge parquet (module docstring), every rule checked per scenario."""
    import pandas as pd
    import pyarrow as pa

    if table.num_rows == 0:
        raise MpbenchError(f"{path}: no rows")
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
    finite = np.isfinite(x).all(axis=1) & np.isfinite(y).all(axis=1)
    for bad, what in (
        (~finite, "NaN, inf or null in trajectories"),
        (~np.isfinite(p), "NaN or inf probabilities"),
        (p < 0, "negative probabilities"),
    ):
        if bad.any():
            n, ids = _first_ids(sid, bad)
            raise MpbenchError(f"{path}: {what} of {n} scenario(s): {ids}")
    rows = pd.DataFrame({"scenario_id": sid, "track_id": tid, "probability": p})
    rows["points"] = pd.util.hash_pandas_object(pd.DataFrame(np.hstack([x, y])), index=False)
    dup = rows.duplicated(keep=False).to_numpy()
    if dup.any():
        n, ids = _first_ids(sid, dup)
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
    k = _common_modes(path, by.size(), "scenario")
    total = by["probability"].sum()
    off = ~np.isclose(1.0, total.to_numpy(), rtol=PROBABILITY_RTOL, atol=PROBABILITY_ATOL)
    if off.any():
        bad = list(total.index[off])
        raise MpbenchError(
            f"{path}: probabilities must sum to 1 per scenario, as the challenge requires "
            f"(np.isclose, rtol {PROBABILITY_RTOL:g}, atol {PROBABILITY_ATOL:g}); {len(bad)} do "
            f"not: {show_ids(bad)} (the first sums to {total[bad[0]]:.6g})"
        )
    codes, ids = pd.factorize(sid)  # scenarios in order of first appearance
    order = np.argsort(codes, kind="stable")  # each scenario's rows together, in file order
    t = np.stack([x, y], axis=-1)[order].reshape(len(ids), k, task.horizon, 2)
    return PredictionFile(
        path, "av2", np.asarray(ids, str), t, p[order].reshape(len(ids), k), tid[order][::k]
    )


def _read_parquet(path: Path, task: Task) -> PredictionFile:
    """Either parquet format, told apart by its columns."""
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except Exception as e:
        reason = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise MpbenchError(f"{path}: not a readable parquet file ({reason})") from None
    if set(AV2_COLUMNS) <= set(table.column_names):
        return _read_av2(path, table, task)
    return _read_long(path, table, task)


def read_predictions(path: Path, task: Task) -> PredictionFile:
    """The checked contents of an .npz or .parquet predictions file (module docstring) for
    `task`; MpbenchError naming the file and the problem."""
    path = Path(path)
    if not path.is_file():
        raise MpbenchError(f"--pred {path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        pf = _read_npz(path, task)
    elif suffix in PARQUET_SUFFIXES:
        pf = _read_parquet(path, task)
    else:
        raise MpbenchError(f"--pred {path}: give an .npz or .parquet predictions file")
    ids, t, p = pf.scene_ids, pf.trajectories, pf.probabilities
    if len(ids) == 0 or t.shape[1] == 0:
        raise MpbenchError(f"{path}: no predictions")
    uniq, counts = np.unique(ids, return_counts=True)
    if (counts > 1).any():
        raise MpbenchError(f"{path}: duplicate scene ids: {show_ids(list(uniq[counts > 1]))}")
    for bad, what in (
        (~np.isfinite(t).reshape(len(ids), -1).all(axis=1), "NaN or inf in the trajectories"),
        (~np.isfinite(p).all(axis=1), "NaN or inf probabilities"),
        ((p < 0).any(axis=1), "negative probabilities"),
    ):
        if bad.any():
            raise MpbenchError(
                f"{path}: {what} of {int(bad.sum())} scene(s): {show_ids(list(ids[bad]))}"
            )
    return pf
