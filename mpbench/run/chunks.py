"""A model's predictions for chunks of scenes, checked before anything is scored (`predict`'s
work and the accuracy suite's: `mpbench.run.predict` is the `predict` command).

`predict_chunk` calls a model's `predict` on one chunk and checks what comes back
(`check_prediction`: a Prediction for exactly these scenes, of the task's shape, finite, with
non-negative probabilities, the value rule files obey too: `mpbench.core.contract.value_faults`).
A chunk that fails is predicted again scene by scene to find the scene at fault, so the run's
error names it. `predict_all` predicts a whole split with a progress bar (for `mpbench predict`,
which writes every prediction); the accuracy suite scores a chunk at a time instead
(`mpbench.run.shards`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from mpbench.core.contract import (
    NEGATIVE_PROBABILITIES,
    NONFINITE_PROBABILITIES,
    NONFINITE_TRAJECTORIES,
    Prediction,
    value_faults,
)
from mpbench.core.log import show_ids
from mpbench.core.scene import Scene
from mpbench.run.records import RunError

BATCH = 256  #: scenes per predict call
#: How a model's output's value faults (`mpbench.core.contract.value_faults`) are worded.
OUTPUT_FAULTS = {
    NONFINITE_TRAJECTORIES: "trajectories with NaN or inf",
    NONFINITE_PROBABILITIES: "probabilities with NaN or inf",
    NEGATIVE_PROBABILITIES: "negative probabilities",
}


class PredictionError(ValueError):
    """A prediction that cannot be scored; `scene_ids` are the scenes at fault, if known."""

    def __init__(self, message: str, scene_ids: Sequence[str] = ()):
        super().__init__(message)
        self.scene_ids = list(scene_ids)


def check_prediction(
    pred, scene_ids: Sequence[str], modes: int | None = None, *, horizon: int
) -> None:
    """Raise PredictionError unless `pred` is a Prediction for exactly these scenes, in order,
    of shape (S, K, horizon, 2) (K = `modes` if given), finite, with non-negative, finite
    probabilities."""
    if not isinstance(pred, Prediction):
        raise PredictionError(f"predict returned {type(pred).__name__}, not a Prediction")
    ids = tuple(scene_ids)
    if tuple(pred.scene_ids) != ids:
        raise PredictionError("predict returned other scene ids, or not in the order given")
    t, p = np.asarray(pred.trajectories), np.asarray(pred.probabilities)
    if t.ndim != 4 or t.shape[0] != len(ids) or t.shape[3:] != (2,):
        raise PredictionError(
            f"trajectories have shape {t.shape}, need (S={len(ids)}, K, {horizon}, 2)"
        )
    if t.shape[2] != horizon:
        raise PredictionError(
            f"{t.shape[2]} steps predicted, the task's horizon is {horizon} (trajectories of "
            f"shape {t.shape})"
        )
    if modes is not None and t.shape[1] != modes:
        raise PredictionError(f"{t.shape[1]} modes returned, registered with modes={modes}")
    if p.shape != t.shape[:2]:
        raise PredictionError(f"probabilities have shape {p.shape}, need {t.shape[:2]}")
    if t.dtype.kind not in "fiu" or p.dtype.kind not in "fiu":
        raise PredictionError(f"non-numeric output (dtypes {t.dtype}, {p.dtype})")
    for fault, bad in value_faults(t, p):
        if bad.any():
            at = [ids[i] for i in np.flatnonzero(bad)]
            raise PredictionError(
                f"{OUTPUT_FAULTS[fault]} for {len(at)} scene(s): {show_ids(at)}", at
            )


def _predict_one_by_one(model, name, scenes, maps, modes, horizon, first: Exception) -> RunError:
    """Find the scene a failing batch fails on; RunError naming it (or the batch)."""
    if isinstance(first, PredictionError) and first.scene_ids:
        return RunError(name, first.scene_ids[0], str(first))
    for s in scenes:
        try:
            check_prediction(model.predict([s], maps), [s.scene_id], modes, horizon=horizon)
        except Exception as e:
            return RunError(name, s.scene_id, f"{type(e).__name__}: {e}")
    return RunError(
        name,
        None,
        f"failed on the batch of {len(scenes)} scenes from {scenes[0].scene_id} but on none "
        f"alone: {type(first).__name__}: {first}",
    )


def predict_chunk(
    model, name: str, chunk: list[Scene], maps, modes: int | None, horizon: int
) -> tuple[Prediction | RunError, float]:
    """`model.predict(chunk, maps)`, checked: (the prediction or the RunError naming the scene
    it fails on, seconds spent in predict)."""
    t0 = time.perf_counter()
    try:
        pred = model.predict(chunk, maps)
        seconds = time.perf_counter() - t0
        check_prediction(pred, [s.scene_id for s in chunk], modes, horizon=horizon)
    except Exception as e:
        seconds = time.perf_counter() - t0
        return _predict_one_by_one(model, name, chunk, maps, modes, horizon, e), seconds
    return pred, seconds


def predict_all(
    model,
    name: str,
    scenes: Sequence[Scene],
    maps,
    batch: int = BATCH,
    modes: int | None = None,
    *,
    horizon: int,
) -> tuple[Prediction | None, RunError | None, float]:
    """Predict every scene in chunks of `batch` with a progress bar: (prediction, None,
    seconds in predict) or (None, the error, seconds)."""
    from tqdm import tqdm

    from mpbench.data.dataset import chunks

    parts, seconds = [], 0.0
    with tqdm(total=len(scenes), desc=name, unit="scene", disable=None, leave=False) as bar:
        for chunk in chunks(scenes, batch):
            pred, s = predict_chunk(model, name, list(chunk), maps, modes, horizon)
            seconds += s
            if isinstance(pred, RunError):
                return None, pred, seconds
            parts.append(pred)
            bar.update(len(chunk))
    return Prediction.concat(parts), None, seconds
