"""What the two nearest-neighbour baselines share: the focal agent's observed and future steps
with gaps filled, step-delta features, and a bank of training trajectories searched with
scikit-learn's `KNeighborsRegressor`, its number of neighbours chosen by cross-validation.

Used by `baselines.nearest_neighbour` (features in the Argoverse normalised frame) and
`baselines.nearest_neighbour_map` (features along a lane centre line); see their docstrings for
what follows the Argoverse baseline and what does not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from sklearn.metrics import make_scorer
from sklearn.model_selection import GridSearchCV, KFold
from sklearn.neighbors import KNeighborsRegressor

from mpbench.core.errors import MpbenchError
from mpbench.core.scene import Scene

#: Numbers of neighbours the cross-validation tries (those a fold's training part can hold).
GRID = (1, 2, 4, 8, 16, 32, 64)
FOLDS = 5
#: Added to the neighbours' feature distances before inverting them into probabilities, so that
#: an exact match (distance 0) gets a finite weight; far below any real distance.
DISTANCE_EPS = 1e-9


class NotFittedError(RuntimeError):
    """`predict` or `bank_summary` before `fit`."""


def fill_gaps(xy: np.ndarray, valid: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Positions at `steps` (K,), linear in time between the valid points of one track, xy
    (T, 2) with valid (T,): steps before the first valid point take its position, steps after
    the last take the last's (np.interp's ends). (K, 2) float64."""
    idx = np.flatnonzero(valid)
    if len(idx) == 0:
        raise ValueError("the track has no valid point")
    pts = xy[idx]
    return np.stack([np.interp(steps, idx, pts[:, 0]), np.interp(steps, idx, pts[:, 1])], axis=1)


def _check_observed(scene: Scene, t_obs: int) -> None:
    if scene.t_obs < t_obs:
        raise MpbenchError(
            f"scene {scene.scene_id}: {scene.t_obs} observed steps, the model reads {t_obs}"
        )


def focal_observed(scene: Scene, t_obs: int) -> np.ndarray:
    """The focal agent's last `t_obs` observed steps, (t_obs, 2) float64, city frame, gaps filled
    from the valid observed points of that window only (never from the future). MpbenchError
    if the scene has fewer observed steps or none of them valid."""
    _check_observed(scene, t_obs)
    lo = scene.t_obs - t_obs
    xy, valid = scene.xy[scene.focal, lo : scene.t_obs], scene.valid[scene.focal, lo : scene.t_obs]
    if not valid.any():
        raise MpbenchError(
            f"scene {scene.scene_id}: the focal agent has no valid point in the last {t_obs} "
            "observed steps"
        )
    return fill_gaps(xy, valid, np.arange(t_obs))


def focal_future(scene: Scene, t_obs: int, horizon: int) -> np.ndarray | None:
    """The focal agent's first `horizon` future steps, (horizon, 2) float64, city frame, interior
    gaps filled linearly from the valid points of the observed window and the future; None when
    the future is too short or its last step is not valid (a tail that would have to be made up).
    """
    _check_observed(scene, t_obs)
    if scene.t_fut < horizon or not scene.valid[scene.focal, scene.t_obs + horizon - 1]:
        return None
    lo, hi = scene.t_obs - t_obs, scene.t_obs + horizon
    xy, valid = scene.xy[scene.focal, lo:hi], scene.valid[scene.focal, lo:hi]
    return fill_gaps(xy, valid, np.arange(t_obs, t_obs + horizon))


def step_deltas(track: np.ndarray) -> np.ndarray:
    """A track (T, 2) -> its T - 1 steps, flattened: (2 (T - 1),)."""
    return np.diff(track, axis=0).reshape(-1)


def mean_displacement(y_true: np.ndarray, y_pred: np.ndarray) -> float:
    """Mean Euclidean distance per step between flattened trajectories (N, 2 H): the ADE."""
    d = np.asarray(y_true).reshape(len(y_true), -1, 2) - np.asarray(y_pred).reshape(
        len(y_pred), -1, 2
    )
    return float(np.hypot(d[..., 0], d[..., 1]).mean())


@dataclass(frozen=True)
class NeighbourModes:
    """K neighbours of each query, nearest first: offsets (Q, K, H, 2) as stored in the bank,
    probabilities (Q, K) (inverse feature distance, normalised), bank indices (Q, K) and feature
    distances (Q, K)."""

    offsets: np.ndarray
    probabilities: np.ndarray
    index: np.ndarray
    distance: np.ndarray


class NeighbourBank:
    """Training features (N, F) and targets (N, 2 H) in a KNeighborsRegressor (distance
    weights, exact brute-force search), n_neighbors chosen by `folds`-fold cross-validation over
    `grid`, scored by the mean displacement of the regressor's output; given only the data
    passed to `fit` (the caller passes the train split, nothing else)."""

    def __init__(
        self,
        min_size: int,
        grid: tuple[int, ...] = GRID,
        folds: int = FOLDS,
        seed: int = 0,
    ):
        if not grid or min(grid) < 1:
            raise ValueError(f"the grid of n_neighbors must be positive integers, got {grid}")
        if folds < 2:
            raise ValueError(f"cross-validation needs at least 2 folds, got {folds}")
        self.min_size, self.grid, self.folds, self.seed = min_size, tuple(grid), folds, seed

    def fit(self, features: np.ndarray, targets: np.ndarray) -> NeighbourBank:
        n = len(features)
        if n < self.min_size:
            raise ValueError(f"needs at least {self.min_size} training scenes, got {n}")
        folds = min(self.folds, n)
        smallest_train = n - -(-n // folds)  # what a fold trains on, at least
        grid = [k for k in self.grid if k <= smallest_train] or [1]
        search = GridSearchCV(
            KNeighborsRegressor(weights="distance", algorithm="brute"),
            {"n_neighbors": grid},
            scoring=make_scorer(mean_displacement, greater_is_better=False),
            cv=KFold(folds, shuffle=True, random_state=self.seed),
            refit=True,
        )
        search.fit(features, targets)
        res = search.cv_results_
        self.regressor_: KNeighborsRegressor = search.best_estimator_
        self.n_neighbors_ = int(search.best_params_["n_neighbors"])
        self.cv_results_ = [
            {
                "n_neighbors": int(k),
                "ade_m": float(-res["mean_test_score"][i]),
                "ade_std_m": float(res["std_test_score"][i]),
                "rank": int(res["rank_test_score"][i]),
            }
            for i, k in enumerate(res["param_n_neighbors"])
        ]
        self.features_, self.targets_ = features, targets
        return self

    @property
    def size(self) -> int:
        return len(self.features_)

    def modes(self, features: np.ndarray, k: int) -> NeighbourModes:
        """The `k` nearest training trajectories of each query (Q, F), nearest first."""
        dist, idx = self.regressor_.kneighbors(features, n_neighbors=k)
        w = 1.0 / (dist + DISTANCE_EPS)
        h = self.targets_.shape[1] // 2
        return NeighbourModes(
            offsets=self.targets_[idx].reshape(len(features), k, h, 2),
            probabilities=w / w.sum(axis=1, keepdims=True),
            index=idx,
            distance=dist,
        )

    def regress(self, features: np.ndarray) -> np.ndarray:
        """The regressor's own output (Q, 2 H): the distance-weighted mean of the futures of the
        n_neighbors_ nearest, what the cross-validation scored."""
        return self.regressor_.predict(features)

    def summary(self) -> dict:
        """What the bank stores: trajectories, feature and target sizes, bytes."""
        return {
            "trajectories": self.size,
            "features": int(self.features_.shape[1]),
            "targets": int(self.targets_.shape[1]),
            "bytes": int(self.features_.nbytes + self.targets_.nbytes),
        }
