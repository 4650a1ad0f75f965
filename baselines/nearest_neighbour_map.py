"""Nearest neighbour with the map, as the Argoverse 1 baseline's map variant does it
(argoverse-forecasting `nn_train_test.py --use_map --use_delta`, `utils/map_features_utils.py`,
`utils/baseline_utils.py`: `get_nt_distance`, `get_xy_from_nt_seq`), K = 6.

What it follows: the focal track is expressed in centre-line curvilinear coordinates (the
official "nt" distances): t the distance along a lane centre line, n the signed offset from it
(left positive). The features are the T - 1 step deltas of (t, n) over the T = `task.t_obs`
observed steps (38 values at Argoverse 1's T = 20); the targets the H = `task.horizon` future
(t, n) relative to the last observed one (60 values at H = 30). K
predictions come from the futures of the K nearest training trajectories, added to the query's
last observed (t, n) and mapped back to the city frame along the query's own centre line
(`get_xy_from_nt`). The search, its cross-validation and the probabilities are those of
`baselines.nearest_neighbour` (shared in `baselines._knn`), on the train split only.

Where it deviates:
- One centre line per scene, for training and prediction alike: the one nearest to the focal
  agent's last observed position among those heading its way (the tangent at the nearest point
  within 90 degrees of its direction of travel, when it moved at least 1 m in the observed
  window), within `max_lane_distance_m`. The official script takes an oracle centre line for
  training (the lane sequence that best contains the observed *and future* trajectory) and up to
  10 candidate centre lines at test time, with `n_neigh` neighbours along each; we predict 6
  neighbours along the one line.
- The lane graph is not in `DrivableMap`, so the official depth-first search over successor
  lanes is approximated: a centre line is extended by the lines that start where it ends (within
  `JOIN_TOL_M`), the straightest first, until `ahead_m` metres lie ahead of the agent (100 m at
  a 3 s horizon, in proportion at others), and backwards by the lines that end where it starts,
  until `behind_m` lie behind (60 m for 2 s observed). Past either end of that path, the first
  and last segments are extended straight (the future often runs past the end; the official
  `get_xy_from_nt` clamps t < 0 to the start instead).
- Fallback: a scene without a map, whose map has no centre lines (Argoverse 1 with OSM or
  raster maps), or with no centre line near enough, is predicted by the plain nearest-neighbour
  model (`baselines.nearest_neighbour`, fitted on every training scene); such training scenes
  only enter that plain bank. `fit_fallbacks_` counts the training scenes without a lane,
  `fallbacks_` the scenes predicted by the plain model since `fit` (over every `predict` call),
  and `fallback_reasons_` both by reason. If fewer than 6 training scenes have a lane, every
  scene falls back.
- Gaps are filled as in `baselines.nearest_neighbour`, before the track is projected.
"""

from __future__ import annotations

import itertools
import weakref
from collections import Counter
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from baselines._knn import (
    FOLDS,
    GRID,
    NeighbourBank,
    NotFittedError,
    focal_future,
    focal_observed,
    step_deltas,
)
from baselines.nearest_neighbour import NearestNeighbour
from mpbench.core.contract import MapLookup, Prediction
from mpbench.core.scene import Scene
from mpbench.core.task import DEFAULT_TASK, Task
from mpbench.models.registry import register_model

#: Lines whose end and start are this close (metres) are taken to join.
JOIN_TOL_M = 1.0
#: Centre lines are sampled this densely (metres) for the nearest-line search.
INDEX_STEP_M = 2.0
#: The agent's direction of travel counts when it moved this far (metres) in the observed window.
MIN_TRAVEL_M = 1.0
#: At most this many lines are chained on each side of the nearest one.
MAX_CHAIN = 64
#: Lane wanted ahead of the agent, by default: this speed over the task's horizon (100 m at 3 s).
LANE_AHEAD_MPS = 100.0 / 3.0
#: Lane wanted behind it, by default: this speed over the observed time (60 m at 2 s).
LANE_BEHIND_MPS = 30.0

NO_MAP, NO_CENTERLINES, NO_LANE = "no map", "no centre lines", "no lane near"


def _angle(v: np.ndarray) -> float:
    return float(np.arctan2(v[1], v[0]))


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


@dataclass(frozen=True)
class LanePath:
    """A polyline (M, 2) city frame, M >= 2, with curvilinear coordinates (t, n): t the arc
    length from its first point, n the signed distance to its left. The first and last segments
    extend without end, so every point has coordinates and every (t, n) a point."""

    points: np.ndarray
    s: np.ndarray  #: (M,) arc length at each point
    dirs: np.ndarray  #: (M - 1, 2) unit segment directions

    @classmethod
    def of(cls, points: np.ndarray) -> LanePath:
        pts = np.asarray(points, np.float64)
        seg = np.diff(pts, axis=0)
        keep = np.concatenate([[True], np.hypot(seg[:, 0], seg[:, 1]) > 1e-9])
        pts = pts[keep]
        if len(pts) < 2:
            raise ValueError("a lane path needs two distinct points")
        seg = np.diff(pts, axis=0)
        length = np.hypot(seg[:, 0], seg[:, 1])
        return cls(pts, np.concatenate([[0.0], np.cumsum(length)]), seg / length[:, None])

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def to_nt(self, xy: np.ndarray) -> np.ndarray:
        """City points (N, 2) -> (N, 2) as (t, n), by the nearest point on the path."""
        xy = np.asarray(xy, np.float64)
        rel = xy[:, None, :] - self.points[None, :-1, :]  # (N, M-1, 2)
        u = np.einsum("nmk,mk->nm", rel, self.dirs)
        lo = np.zeros(len(self.dirs))
        hi = np.diff(self.s)
        lo[0], hi[-1] = -np.inf, np.inf
        uc = np.clip(u, lo, hi)
        off = rel - uc[..., None] * self.dirs[None]
        j = np.argmin(np.hypot(off[..., 0], off[..., 1]), axis=1)
        r = np.arange(len(xy))
        d, rj = self.dirs[j], rel[r, j]
        return np.stack([self.s[j] + uc[r, j], d[:, 0] * rj[:, 1] - d[:, 1] * rj[:, 0]], axis=1)

    def to_xy(self, nt: np.ndarray) -> np.ndarray:
        """(..., 2) as (t, n) -> city points (..., 2): along the segment that holds t (the end
        segments extended), then n to its left."""
        nt = np.asarray(nt, np.float64)
        t, n = nt[..., 0], nt[..., 1]
        j = np.clip(np.searchsorted(self.s, t, side="right") - 1, 0, len(self.dirs) - 1)
        d = self.dirs[j]
        left = np.stack([-d[..., 1], d[..., 0]], axis=-1)
        return self.points[j] + (t - self.s[j])[..., None] * d + n[..., None] * left


class LaneIndex:
    """The centre lines of one map, for nearest-line search and chaining."""

    def __init__(self, centerlines: tuple[np.ndarray, ...]):
        self.lines = [
            np.asarray(c, np.float64) for c in centerlines if len(c) >= 2 and np.isfinite(c).all()
        ]
        self.lines = [c for c in self.lines if np.ptp(c, axis=0).max() > 0]
        dense, owner = [], []
        for i, c in enumerate(self.lines):
            p = _densify(c, INDEX_STEP_M)
            dense.append(p)
            owner.append(np.full(len(p), i))
        self.empty = not self.lines
        if self.empty:
            return
        self.owner = np.concatenate(owner)
        self.tree = cKDTree(np.concatenate(dense))
        self.starts = cKDTree(np.stack([c[0] for c in self.lines]))
        self.ends = cKDTree(np.stack([c[-1] for c in self.lines]))
        self.chord = np.array([_angle(c[-1] - c[0]) for c in self.lines])
        self.end_tangent = np.array([_angle(c[-1] - c[-2]) for c in self.lines])
        self.start_tangent = np.array([_angle(c[1] - c[0]) for c in self.lines])

    def nearest(self, point: np.ndarray, heading: np.ndarray | None, max_dist: float):
        """(line index, distance) of the nearest line within `max_dist` whose tangent at its
        nearest point is within 90 degrees of `heading` (unit vector; None: any), or None.
        Ties within 1 cm go to the better aligned line."""
        near = self.tree.query_ball_point(point, max_dist + INDEX_STEP_M)
        best = None
        for i in sorted({int(self.owner[k]) for k in near}):
            dist, tangent = _nearest_on_line(self.lines[i], point)
            align = float(tangent @ heading) if heading is not None else 1.0
            if dist > max_dist or align <= 0:
                continue
            key = (round(dist, 2), -align)
            if best is None or key < best[0]:
                best = (key, i, dist)
        return None if best is None else (best[1], best[2])

    def path(self, line: int, point: np.ndarray, ahead_m: float, behind_m: float) -> LanePath:
        """Line `line` chained forward and backward (the straightest joining line each time)
        until `ahead_m` lie ahead of `point`'s projection and `behind_m` behind it."""
        base = LanePath.of(self.lines[line])
        t0 = float(base.to_nt(point[None])[0, 0])
        parts, visited = [self.lines[line]], {line}
        ahead, cur = base.length - t0, line
        for _ in range(MAX_CHAIN):
            if ahead >= ahead_m:
                break
            near = self.starts.query_ball_point(self.lines[cur][-1], JOIN_TOL_M)
            cands = [j for j in near if j not in visited]
            if not cands:
                break
            cur = min(cands, key=lambda j: (abs(_wrap(self.chord[j] - self.end_tangent[cur])), j))
            visited.add(cur)
            parts.append(self.lines[cur])
            ahead += LanePath.of(self.lines[cur]).length
        behind, cur = t0, line
        for _ in range(MAX_CHAIN):
            if behind >= behind_m:
                break
            near = self.ends.query_ball_point(self.lines[cur][0], JOIN_TOL_M)
            cands = [j for j in near if j not in visited]
            if not cands:
                break
            cur = min(cands, key=lambda j: (abs(_wrap(self.chord[j] - self.start_tangent[cur])), j))
            visited.add(cur)
            parts.insert(0, self.lines[cur])
            behind += LanePath.of(self.lines[cur]).length
        return LanePath.of(np.concatenate(parts))


def _densify(line: np.ndarray, step: float) -> np.ndarray:
    """Points along a polyline no more than `step` apart, its vertices included."""
    out = [line[:1]]
    for a, b in itertools.pairwise(line):
        k = max(1, int(np.ceil(np.hypot(*(b - a)) / step)))
        out.append(a + (b - a) * (np.arange(1, k + 1) / k)[:, None])
    return np.concatenate(out)


def _nearest_on_line(line: np.ndarray, p: np.ndarray) -> tuple[float, np.ndarray]:
    """Distance from p to a polyline (segments clipped at its ends) and the unit tangent of the
    segment that holds the nearest point."""
    a, seg = line[:-1], np.diff(line, axis=0)
    l2 = np.einsum("mk,mk->m", seg, seg)
    ok = l2 > 0
    a, seg, l2 = a[ok], seg[ok], l2[ok]
    u = np.clip(np.einsum("mk,mk->m", p - a, seg) / l2, 0.0, 1.0)
    off = p - (a + u[:, None] * seg)
    d = np.hypot(off[:, 0], off[:, 1])
    j = int(np.argmin(d))
    return float(d[j]), seg[j] / np.sqrt(l2[j])


_INDEXES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def lane_index(drivable_map) -> LaneIndex:
    """The LaneIndex of a DrivableMap, built once per map object."""
    idx = _INDEXES.get(drivable_map)
    if idx is None:
        idx = _INDEXES[drivable_map] = LaneIndex(drivable_map.centerlines)
    return idx


def travel_direction(observed: np.ndarray) -> np.ndarray | None:
    """Unit direction from the latest observed point at least MIN_TRAVEL_M before the last to
    the last, or None if the agent never moved that far."""
    d = observed[-1] - observed[:-1]
    far = np.flatnonzero(np.hypot(d[:, 0], d[:, 1]) >= MIN_TRAVEL_M)
    if not len(far):
        return None
    v = d[far[-1]]
    return v / np.hypot(*v)


class NearestNeighbourMap:
    """Nearest neighbour on centre-line (t, n) step deltas; plain nearest neighbour where a
    scene has no centre line."""

    modes = 6

    def __init__(
        self,
        task: Task = DEFAULT_TASK,
        grid: tuple[int, ...] = GRID,
        folds: int = FOLDS,
        seed: int = 0,
        max_lane_distance_m: float = 5.0,
        ahead_m: float | None = None,
        behind_m: float | None = None,
    ):
        self.plain_ = NearestNeighbour(task, grid, folds, seed)
        self.task = task
        self.t_obs, self.horizon = task.t_obs, task.horizon
        self.grid, self.folds, self.seed = tuple(grid), folds, seed
        self.max_lane_distance_m = max_lane_distance_m
        obs_s, fut_s = task.seconds
        self.ahead_m = LANE_AHEAD_MPS * fut_s if ahead_m is None else ahead_m
        self.behind_m = LANE_BEHIND_MPS * obs_s if behind_m is None else behind_m
        self.lane_bank_: NeighbourBank | None = None
        self._fitted = False

    def lane(
        self, scene: Scene, maps: MapLookup | None, observed: np.ndarray
    ) -> tuple[LanePath | None, str]:
        """The scene's lane path, or None and why it has none."""
        m = maps.lookup(scene).map if maps is not None else None
        if m is None:
            return None, NO_MAP
        index = lane_index(m)
        if index.empty:
            return None, NO_CENTERLINES
        hit = index.nearest(observed[-1], travel_direction(observed), self.max_lane_distance_m)
        if hit is None:
            return None, NO_LANE
        return index.path(hit[0], observed[-1], self.ahead_m, self.behind_m), ""

    def fit(self, scenes: list[Scene], maps: MapLookup | None = None) -> None:
        """The plain model on every training scene; the lane bank on those with a lane."""
        self.plain_.fit(scenes)
        feats, targets = [], []
        self.fallback_reasons_: Counter = Counter()
        for s in scenes:
            fut = focal_future(s, self.t_obs, self.horizon)
            if fut is None:
                continue
            obs = focal_observed(s, self.t_obs)
            path, why = self.lane(s, maps, obs)
            if path is None:
                self.fallback_reasons_[f"fit: {why}"] += 1
                continue
            nt = path.to_nt(np.concatenate([obs, fut]))
            feats.append(step_deltas(nt[: self.t_obs]))
            targets.append((nt[self.t_obs :] - nt[self.t_obs - 1]).reshape(-1))
        self.fit_fallbacks_ = sum(self.fallback_reasons_.values())
        self.skipped_ = self.plain_.skipped_
        self.lane_bank_ = None
        if len(feats) >= self.modes:
            self.lane_bank_ = NeighbourBank(self.modes, self.grid, self.folds, self.seed).fit(
                np.array(feats), np.array(targets)
            )
        main = self.lane_bank_ if self.lane_bank_ is not None else self.plain_.bank_
        self.n_neighbors_, self.cv_results_ = main.n_neighbors_, main.cv_results_
        self.fallbacks_ = 0
        self._fitted = True

    def predict(self, scenes: list[Scene], maps: MapLookup | None = None) -> Prediction:
        if not self._fitted:
            raise NotFittedError("nearest neighbour + map: call fit (on the train split) first")
        traj = np.empty((len(scenes), self.modes, self.horizon, 2))
        prob = np.empty((len(scenes), self.modes))
        on_lane, feats, paths, last, plain = [], [], [], [], []
        for i, s in enumerate(scenes):
            obs = focal_observed(s, self.t_obs)
            path, why = self.lane(s, maps, obs) if self.lane_bank_ is not None else (None, "")
            if path is None:
                plain.append(i)
                self.fallback_reasons_[f"predict: {why or 'fewer than 6 train lanes'}"] += 1
                continue
            nt = path.to_nt(obs)
            on_lane.append(i)
            feats.append(step_deltas(nt))
            paths.append(path)
            last.append(nt[-1])
        if on_lane:
            near = self.lane_bank_.modes(np.stack(feats), self.modes)
            for r, i in enumerate(on_lane):
                traj[i] = paths[r].to_xy(last[r] + near.offsets[r])
                prob[i] = near.probabilities[r]
        if plain:
            p = self.plain_.predict([scenes[i] for i in plain])
            traj[plain], prob[plain] = p.trajectories, p.probabilities
        self.fallbacks_ += len(plain)
        return Prediction(traj, prob, tuple(s.scene_id for s in scenes))

    def lane_use(self, scenes: list[Scene], maps: MapLookup | None) -> Counter:
        """How `predict` treats each of `scenes`: on a centre line ("centre line") or by the
        plain model, by reason."""
        if not self._fitted:
            raise NotFittedError("nearest neighbour + map: call fit (on the train split) first")
        if self.lane_bank_ is None:
            return Counter({"fewer than 6 train lanes": len(scenes)})
        use = Counter()
        for s in scenes:
            path, why = self.lane(s, maps, focal_observed(s, self.t_obs))
            use["centre line" if path is not None else why] += 1
        return use

    def accuracy_notes(self, scenes: list[Scene], maps: MapLookup | None) -> list[str]:
        """For the accuracy table: how many scenes used a centre line, how many fell back."""
        use = self.lane_use(scenes, maps)
        lanes = use.pop("centre line", 0)
        why = ", ".join(f"{k}: {v}" for k, v in sorted(use.items()))
        back = sum(use.values())
        fit = self.fit_fallbacks_
        return [
            f"centre lines for {lanes} of {len(scenes)} scenes scored; {back} fell back to "
            f"nearest_neighbour" + (f" ({why})" if why else "") + f"; {fit} training scenes "
            "without a lane went to the fallback's bank only"
        ]

    def bank_summary(self) -> dict:
        """What the fitted model stores: the lane bank and the plain (fallback) bank."""
        if not self._fitted:
            raise NotFittedError("nearest neighbour + map: call fit (on the train split) first")
        lane = self.lane_bank_.summary() if self.lane_bank_ is not None else None
        plain = self.plain_.bank_summary()
        return {
            "trajectories": (lane["trajectories"] if lane else 0) + plain["trajectories"],
            "bytes": (lane["bytes"] if lane else 0) + plain["bytes"],
            "lane": lane,
            "plain": plain,
        }


@register_model(family="baseline", input_kind="Map + Traj.", modes=6, needs_map=True)
def nearest_neighbour_map(task: Task = DEFAULT_TASK, **kw) -> NearestNeighbourMap:
    """Nearest neighbour + map (Argoverse 1 baseline): centre-line (t, n) step deltas, K = 6."""
    return NearestNeighbourMap(task, **kw)
