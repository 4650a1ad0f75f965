"""argoverse-api's h5 submission, written only: what `mpbench predict` writes for .h5 on the av1
task. mpbench does not read it (`mpbench score` takes npz or parquet): reading, like writing,
would need h5py, which mpbench does not depend on, so the suite could not test it here.

The layout of argoverse-api's `argoverse/evaluation/competition_util.py`
`generate_forecasting_h5`: one dataset `argoverse_forecasting`, gzip level 9, of rows
`[sequence id, x, y, probability]` (x and y rounded to float32 as it does), the 30 steps of each
mode in turn, the modes of each sequence in turn. Sequence ids must be integers (Argoverse 1's
file stems).
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mpbench.core.atomic import atomic_write
from mpbench.core.contract import Prediction
from mpbench.core.errors import MpbenchError
from mpbench.formats.common import Format

H5_DATASET = "argoverse_forecasting"
H5_GZIP_LEVEL = 9


def check_writable(path: Path) -> None:
    """MpbenchError naming --out unless h5py is installed."""
    try:
        import h5py  # noqa: F401
    except ImportError:
        raise MpbenchError(
            f"--out {path}: writing argoverse-api's .h5 needs h5py, which is not installed "
            "(pip install h5py), or write .npz"
        ) from None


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


def write(path: Path, pred: Prediction, track_ids: Sequence[str] | None = None) -> Path:
    """The h5 (module docstring), built in memory and written atomically; it holds no track
    ids."""
    import h5py

    rows = h5_rows(pred)
    buf = io.BytesIO()
    with h5py.File(buf, "w") as hf:
        hf.create_dataset(H5_DATASET, data=rows, compression="gzip", compression_opts=H5_GZIP_LEVEL)
    return atomic_write(path, lambda f: f.write(buf.getvalue()))


FORMAT = Format(
    "h5",
    "argoverse-api's h5",
    (".h5",),
    task="av1",
    write=write,
    predict_suffix=".h5",
    check_writable=check_writable,
)
