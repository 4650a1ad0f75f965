"""Submission files: the formats `mpbench predict` writes, ready to upload, and their names.

| format | suffix | tasks | layout |
| --- | --- | --- | --- |
| `npz`: mpbench's | .npz | any | `scene_id` (S,), `trajectories` (S, K, H, 2), `probabilities` |
| `av2`: av2-api's challenge submission | .parquet | av2 | one row per (scenario, track, mode) |
| `h5`: argoverse-api's | .h5 | av1 | one float64 dataset, a row per (sequence, mode, step) |

**av2** is what av2-api's `ChallengeSubmission.to_parquet` writes and `from_parquet` reads
(`av2/datasets/motion_forecasting/eval/submission.py`): columns `scenario_id` (string), `track_id`
(string: the scenario's focal track), `probability` (double; a scenario's sum to 1 within
`np.isclose`'s default tolerance, which `ChallengeSubmission` checks), `predicted_trajectory_x` and
`predicted_trajectory_y` (lists of the task's 60 doubles, metres, city frame).

**h5** is the layout of argoverse-api's `argoverse/evaluation/competition_util.py`
`generate_forecasting_h5`: one dataset `argoverse_forecasting`, gzip level 9, of rows
`[sequence id, x, y, probability]` (x and y rounded to float32 as it does), the 30 steps of each
mode in turn, the modes of each sequence in turn. Sequence ids must be integers (Argoverse 1's file
stems). Writing it needs h5py, which mpbench does not depend on.

Each file holds a scene's `task.k_multi` (six) most probable modes, most probable first (ties in
the model's order), their probabilities renormalised to sum to 1: the modes and probabilities the
metrics score at K (`mpbench.eval.metrics.rank_modes`, the one rule of both leaderboards), so
scoring the file reproduces `mpbench run`'s numbers for a model of any number of modes, and
argoverse-api's DAC, which takes the first K modes as submitted, scores the most probable as
mpbench does. Writes are atomic (`mpbench.core.atomic`).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from mpbench.core.atomic import atomic_write
from mpbench.core.contract import Prediction
from mpbench.core.errors import MpbenchError
from mpbench.core.task import Task

NPZ_ARRAYS = ("scene_id", "trajectories", "probabilities")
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
H5_DATASET = "argoverse_forecasting"
H5_GZIP_LEVEL = 9

#: Format by suffix, and the task it is for (None: any).
FORMATS = {".npz": ("npz", None), ".parquet": ("av2", "av2"), ".h5": ("h5", "av1")}
DESCRIPTIONS = {
    "npz": "mpbench's npz",
    "av2": "av2-api's challenge submission parquet",
    "h5": "argoverse-api's h5",
}


def submission_format(path: Path, task: Task) -> str:
    """The format `path`'s suffix asks for ("npz", "av2" or "h5"), checked against the task (and,
    for h5, that h5py is installed); MpbenchError naming --out otherwise."""
    path = Path(path)
    fmt, for_task = FORMATS.get(path.suffix.lower(), (None, None))
    if fmt is None:
        ok = ", ".join(f"{s} ({DESCRIPTIONS[f]})" for s, (f, _) in FORMATS.items())
        raise MpbenchError(f"--out {path}: give a file ending in {ok}")
    if for_task is not None and task.name != for_task:
        raise MpbenchError(
            f"--out {path}: {DESCRIPTIONS[fmt]} is for the {for_task} task, not {task.name} "
            f"({task.caption()}); write .npz instead"
        )
    if fmt == "h5":
        try:
            import h5py  # noqa: F401
        except ImportError:
            raise MpbenchError(
                f"--out {path}: writing argoverse-api's .h5 needs h5py, which is not installed "
                "(pip install h5py), or write .npz"
            ) from None
    return fmt


def top_modes(pred: Prediction, k: int) -> Prediction:
    """Each scene's min(k, K) most probable modes, most probable first (ties in the model's
    order), their probabilities renormalised to sum to 1: exactly what the metrics score at k
    (`mpbench.eval.metrics.top_k`, whose rule `run` applies too), so the file scores as `run`
    does."""
    from mpbench.eval.metrics import top_k

    t, p = top_k(np.asarray(pred.trajectories, np.float64), pred.probabilities, k)
    return Prediction(t, p, pred.scene_ids)


def write_npz(path: Path, pred: Prediction) -> Path:
    def write(f) -> None:
        np.savez(
            f,
            scene_id=np.asarray(pred.scene_ids, dtype=str),
            trajectories=np.asarray(pred.trajectories, np.float64),
            probabilities=np.asarray(pred.probabilities, np.float64),
        )

    return atomic_write(path, write)


def av2_table(pred: Prediction, track_ids):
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


def write_av2_parquet(path: Path, pred: Prediction, track_ids) -> Path:
    """av2-api's challenge parquet (module docstring): pred's probabilities must sum to 1."""
    import pyarrow.parquet as pq

    table = av2_table(pred, track_ids)
    return atomic_write(path, lambda f: pq.write_table(table, f))


def h5_rows(pred: Prediction) -> np.ndarray:
    """(S*K*H, 4) float64 rows [sequence id, x, y, probability] in generate_forecasting_h5's
    order; MpbenchError if a scene id is not an integer."""
    bad = [sid for sid in pred.scene_ids if not sid.isdigit()]
    if bad:
        raise MpbenchError(
            f"argoverse-api's h5 names sequences by integer ids; {len(bad)} scene id(s) are not "
            f"integers (first: {bad[0]!r}): write .npz instead"
        )
    t = np.asarray(pred.trajectories)
    s, k, h, _ = t.shape
    rows = np.empty((s, k, h, 4))
    rows[..., 0] = np.array([int(sid) for sid in pred.scene_ids], np.float64)[:, None, None]
    rows[..., 1:3] = t.astype(np.float32)
    rows[..., 3] = np.asarray(pred.probabilities)[:, :, None]
    return rows.reshape(-1, 4)


def write_h5(path: Path, pred: Prediction) -> Path:
    """argoverse-api's h5 (module docstring), built in memory and written atomically."""
    import h5py

    rows = h5_rows(pred)
    buf = io.BytesIO()
    with h5py.File(buf, "w") as hf:
        hf.create_dataset(H5_DATASET, data=rows, compression="gzip", compression_opts=H5_GZIP_LEVEL)
    return atomic_write(path, lambda f: f.write(buf.getvalue()))


def write_submission(path: Path, pred: Prediction, track_ids, task: Task) -> str:
    """Write `pred` (its top task.k_multi modes, renormalised) to `path` in the format its suffix
    names (`submission_format`); track_ids (S,): each scene's focal track, for av2. Returns the
    format."""
    fmt = submission_format(path, task)
    top = top_modes(pred, task.k_multi)
    if fmt == "npz":
        write_npz(path, top)
    elif fmt == "av2":
        write_av2_parquet(path, top, track_ids)
    else:
        write_h5(path, top)
    return fmt
