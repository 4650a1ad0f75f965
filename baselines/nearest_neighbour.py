"""Nearest neighbour, as the Argoverse 1 baseline does it (argoverse-forecasting,
`nn_train_test.py`, `utils/nn_utils.py`, `utils/baseline_utils.py`), K = 6.

It is made for a task (`mpbench.core.task.Task`): T = `task.t_obs` observed steps, H =
`task.horizon` future steps; the numbers below are Argoverse 1's (T = 20, H = 30), the official
baseline's.

What it follows:
- Normalisation (`get_normalized_traj`): each focal track is translated so that its first
  observed point is the origin and rotated so that its last observed point lies on +x (no
  rotation when the two coincide); predictions are rotated and translated back
  (`normalized_to_map_coordinates`).
- Step deltas (`--use_delta`, `get_relative_distance`): the features are the T - 1 = 19 steps
  between the T = 20 observed points of the normalised track, (dx, dy) each, 38 values; the
  targets are the H = 30 future points relative to the last observed one, 60 values: the
  running sum of the future's step deltas, as `get_abs_traj` adds them back onto the last
  observed point.
- scikit-learn `KNeighborsRegressor` with `weights="distance"` over a grid of n_neighbors,
  chosen by `GridSearchCV` with a custom scorer.
- K trajectories from the futures of the K nearest training trajectories (`kneighbors` with
  `n_neighbors=K`, `infer_and_save_traj_absolute`), each added to the query's own last observed
  point and de-normalised with the query's transform.

Where it deviates:
- The search is fitted on the train split only: the official script concatenates train and val
  before its grid search. `fit` here sees only what it is given, which is the train split.
- The cross-validation is 5-fold (shuffled, seeded) over n_neighbors in 1, 2, 4, ..., 64 (those a
  fold can hold), scored by the mean displacement (ADE) of the regressor's distance-weighted
  output, not 3-fold over n_neighbors 1, 8, 16 with a mean-squared-error scorer; the official
  grid's StandardScaler and PCA(32) options are not searched (the features are metres already).
  The chosen `n_neighbors_` and the table `cv_results_` are kept for the records. As in the
  official script, the chosen n_neighbors sets the regressor (`regress`), while the K modes come
  from the K nearest neighbours themselves, whatever n_neighbors was chosen.
- Probabilities, which the official script does not give: the inverse feature distance of each
  of the 6 neighbours, normalised, so modes are ranked nearest first and K = 1 (top-1 by
  probability) is the nearest neighbour's future.
- Gaps: Argoverse 1 focal tracks are complete; here a focal track with missing observed steps is
  filled linearly in time between its valid observed points (before the first valid point and
  after the last, their positions are held), from the observed window only. For training, the
  future's interior gaps are filled the same way (from the observed window and the future); a
  training scene whose future is shorter than H steps or whose H-th future step is not valid is
  left out (counted in `skipped_`).
- Scenes with more than T observed steps (Argoverse 2's 50 at Argoverse 1's task) use their last
  T; a scene with fewer is an error (a made-up start of the track would be a feature).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from baselines._knn import (
    FOLDS,
    GRID,
    NeighbourBank,
    NotFittedError,
    focal_future,
    focal_observed,
    step_deltas,
)
from mpbench.core.contract import MapLookup, Prediction, TaskSized
from mpbench.core.scene import AgentFrame, Scene
from mpbench.core.task import DEFAULT_TASK, Task
from mpbench.models.registry import register_model


def normalising_frame(observed: np.ndarray) -> AgentFrame:
    """The Argoverse normalisation of an observed track (T, 2): origin at its first point, +x
    towards its last (heading 0 when they coincide). `to_local` normalises, `to_city` undoes it."""
    d = observed[-1] - observed[0]
    heading = float(np.arctan2(d[1], d[0])) if (d[0] != 0 or d[1] != 0) else 0.0
    return AgentFrame(origin=np.asarray(observed[0], np.float64), heading=heading)


class NearestNeighbour(TaskSized):
    """Nearest neighbour on normalised step deltas; K = 6 from the six nearest futures."""

    modes = 6

    def __init__(
        self,
        task: Task = DEFAULT_TASK,
        grid: tuple[int, ...] = GRID,
        folds: int = FOLDS,
        seed: int = 0,
    ):
        self.task = task
        self.grid, self.folds, self.seed = tuple(grid), folds, seed
        self.bank_: NeighbourBank | None = None

    # ------------------------------------------------------------------ features

    def encode(self, observed: np.ndarray) -> tuple[np.ndarray, AgentFrame, np.ndarray]:
        """An observed track (t_obs, 2), city frame -> (features (2 (t_obs - 1),), the
        normalising frame, the last observed point in it (2,))."""
        frame = normalising_frame(observed)
        local = frame.to_local(observed)
        return step_deltas(local), frame, local[-1]

    def training_set(self, scenes: Sequence[Scene]) -> tuple[np.ndarray, np.ndarray]:
        """Features (N, F) and targets (N, 2 horizon) of the N scenes with a usable focal future
        (`focal_future`), read one scene at a time: nothing but these arrays is kept."""
        feats, targets = [], []
        for s in scenes:
            fut = focal_future(s, self.t_obs, self.horizon)
            if fut is None:
                continue
            x, frame, last = self.encode(focal_observed(s, self.t_obs))
            feats.append(x)
            targets.append((frame.to_local(fut) - last).reshape(-1))
        f = 2 * (self.t_obs - 1)
        return (
            np.array(feats, np.float64).reshape(-1, f),
            np.array(targets, np.float64).reshape(-1, 2 * self.horizon),
        )

    # ------------------------------------------------------------------ contract

    def fit(self, scenes: list[Scene], maps: MapLookup | None = None) -> None:
        """Cross-validate n_neighbors on `scenes` (the train split) and keep them as the bank."""
        x, y = self.training_set(scenes)
        self.skipped_ = len(scenes) - len(x)
        if len(x) < self.modes:
            raise ValueError(
                f"nearest neighbour needs at least {self.modes} training scenes with a full "
                f"{self.horizon}-step future, got {len(x)} (of {len(scenes)})"
            )
        self.bank_ = NeighbourBank(self.modes, self.grid, self.folds, self.seed).fit(x, y)
        self.n_neighbors_ = self.bank_.n_neighbors_
        self.cv_results_ = self.bank_.cv_results_

    def predict(self, scenes: list[Scene], maps: MapLookup | None = None) -> Prediction:
        bank = self._bank()
        ids = tuple(s.scene_id for s in scenes)
        if not scenes:
            return Prediction(
                np.empty((0, self.modes, self.horizon, 2)), np.empty((0, self.modes)), ids
            )
        encoded = [self.encode(focal_observed(s, self.t_obs)) for s in scenes]
        near = bank.modes(np.stack([e[0] for e in encoded]), self.modes)
        traj = np.empty((len(scenes), self.modes, self.horizon, 2))
        for i, (_, frame, last) in enumerate(encoded):
            traj[i] = frame.to_city(last + near.offsets[i])
        return Prediction(traj, near.probabilities, ids)

    # ------------------------------------------------------------------ records

    def regress(self, scenes: list[Scene]) -> np.ndarray:
        """The cross-validated regressor's single trajectory per scene, (S, horizon, 2), city
        frame: the distance-weighted mean of the n_neighbors_ nearest futures."""
        encoded = [self.encode(focal_observed(s, self.t_obs)) for s in scenes]
        out = self._bank().regress(np.stack([e[0] for e in encoded]))
        out = out.reshape(len(scenes), self.horizon, 2)
        return np.stack([f.to_city(last + o) for (_, f, last), o in zip(encoded, out, strict=True)])

    def bank_summary(self) -> dict:
        """What the fitted model stores: trajectories, feature and target sizes, bytes."""
        return self._bank().summary()

    def _bank(self) -> NeighbourBank:
        if self.bank_ is None:
            raise NotFittedError("nearest neighbour: call fit (on the train split) first")
        return self.bank_


@register_model(family="baseline", input_kind="Traj.", modes=6)
def nearest_neighbour(task: Task = DEFAULT_TASK, **kw) -> NearestNeighbour:
    """Nearest neighbour (Argoverse 1 baseline): normalised step deltas, K = 6 nearest futures."""
    return NearestNeighbour(task, **kw)
