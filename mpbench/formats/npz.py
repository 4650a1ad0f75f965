"""mpbench's npz (`numpy.savez`), read and written: what `mpbench predict` writes for any task
and `mpbench score` reads. Three arrays:

- `scene_id` (S,) str (integers are read as their decimal strings),
- `trajectories` (S, K, H, 2) float, x then y, city frame, metres, H the task's horizon,
- `probabilities` (S, K) float, non-negative (normalised by the metrics, all zero: uniform;
  scenes off 1 are counted and said, `mpbench.eval.scoring.renormalised_note`).
"""

from __future__ import annotations

import zipfile
import zlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mpbench.core.atomic import atomic_write
from mpbench.core.contract import Prediction
from mpbench.core.errors import MpbenchError
from mpbench.core.task import Task
from mpbench.formats.common import Format, PredictionFile, wrong_horizon

NPZ_ARRAYS = ("scene_id", "trajectories", "probabilities")
#: What numpy raises on a damaged archive.
UNREADABLE = (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error)


def _arrays(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The three arrays of an npz archive, without pickle; MpbenchError naming the file."""
    if not zipfile.is_zipfile(path):
        raise MpbenchError(f"{path}: not an npz file (numpy.savez writes a zip archive)")
    try:
        z = np.load(path, allow_pickle=False)
    except UNREADABLE as e:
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
        except UNREADABLE as e:
            raise MpbenchError(f"{path}: not a readable npz file ({e})") from None
    return ids, t, p


def read(path: Path, task: Task) -> PredictionFile:
    """The npz's arrays, their kinds and shapes checked against `task`."""
    ids, t, p = _arrays(path)
    if ids.ndim != 1 or ids.dtype.kind not in "USiu":
        raise MpbenchError(f"{path}: scene_id must be a 1-d str array, got {ids.dtype} {ids.shape}")
    ids = ids.astype(str)
    if t.ndim != 4 or t.shape[0] != len(ids) or t.shape[3] != 2 or t.dtype.kind not in "fiu":
        raise MpbenchError(
            f"{path}: trajectories must be numbers of shape (S={len(ids)}, K, {task.horizon}, 2), "
            f"got {t.dtype} {t.shape}"
        )
    if t.shape[2] != task.horizon:
        raise wrong_horizon(path, t.shape[2], task)
    if p.shape != t.shape[:2] or p.dtype.kind not in "fiu":
        raise MpbenchError(
            f"{path}: probabilities must be numbers of shape (S, K) = {t.shape[:2]}, "
            f"got {p.dtype} {p.shape}"
        )
    return PredictionFile(path, FORMAT.name, ids, t.astype(np.float64), p.astype(np.float64))


def write(path: Path, pred: Prediction, track_ids: Sequence[str] | None = None) -> Path:
    """`pred` as the three arrays, float64, atomically; the npz holds no track ids."""

    def save(f) -> None:
        np.savez(
            f,
            scene_id=np.asarray(pred.scene_ids, dtype=str),
            trajectories=np.asarray(pred.trajectories, np.float64),
            probabilities=np.asarray(pred.probabilities, np.float64),
        )

    return atomic_write(path, save)


FORMAT = Format(
    "npz", "mpbench's npz", (".npz",), task=None, read=read, write=write, predict_suffix=".npz"
)
