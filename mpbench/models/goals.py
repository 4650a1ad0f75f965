"""Map-based goal points (paper, "Map-based Features"): where the focal agent may end up at the
end of the task's horizon (H = 3 s for Argoverse 1's task, 6 s for Argoverse 2's).

From the focal agent's observed track (the task's last `t_obs` observed steps): its heading and
speed at the last observed step, smoothed with the paper's forgetting factor
(`smoothed_heading_speed`). The reachable range is a circle of
radius H * v (at least `min_radius_m`, at most `max_speed_mps` * H; `accel_mps2` widens it); r
drivable cells are drawn at random inside it, those outside the heading cone (the non-holonomic
filter: within ±`cone_deg` of the smoothed heading) are dropped, and `n_goals` of the rest are the
goal points, in the focal agent's frame (`Scene.frame()`: origin at its last observed position,
its heading along +x). The paper does not say how the fixed number is chosen: here by weighted
farthest-point sampling from the cell nearest the constant-velocity end point, each cell's gap
weighted by 1 / (1 + angle off the heading / `focus_deg`), so the goals cover the reachable area
and are denser near the heading (on train: better than a random subset, plain farthest-point
sampling, or the 32 cells farthest from the agent).

Fallbacks, so that every scene gets exactly `n_goals` points (`GoalResult.fallback` names the
widest step a scene needed):
  ""           enough sampled cells lie in the cone;
  "wide_cone"  too few: cells within twice the cone's half-angle fill the rest;
  "circle"     still too few: cells anywhere in the circle fill the rest;
  "cv"         still too few drivable cells: points of the constant-velocity line fill the rest;
  "no_map"     the scene has no map: the constant-velocity line alone.
The constant-velocity line is points along the estimated heading at distances spread evenly over
(0, 1.5] * the circle's radius: braking, constant speed and speeding up. 1.5 was best on train
(1.25 to 2 tried; fans of 3 headings at ±5° or ±10° were worse).

Draws are seeded by the scene's source and id with `GoalSettings.seed`, so a scene gets the same
points in training and evaluation, in any batch, on any machine. `GoalSettings.for_task(task)`
gives the settings of a task (H and the observed window); the defaults are those of
`mpbench.core.task.DEFAULT_TASK`. The other settings were tuned at 3 s and are kept at every H.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, replace

import numpy as np

from mpbench.core.scene import Scene
from mpbench.core.task import DEFAULT_TASK, Task
from mpbench.maps.raster import DrivableMap

FALLBACKS = ("", "wide_cone", "circle", "cv", "no_map")
_CV_REACH = 1.5  #: the constant-velocity line reaches 1.5 times the circle's radius


@dataclass(frozen=True)
class GoalSettings:
    """Goal-point parameters. λ, the cone, r, the minimum radius and `focus_deg` were tuned on
    the train splits of the synthetic world and of the AV1 sample with the OSM map (distance from
    the true end point to the nearest goal point, as `mpbench goals` measures it)."""

    n_goals: int = 32
    #: H, the prediction horizon, seconds (the paper's 3 s: Argoverse 1's task); `for_task`.
    horizon_s: float = DEFAULT_TASK.seconds[1]
    #: Observed steps read, the last ones of a scene's observation (`for_task`).
    t_obs: int = DEFAULT_TASK.t_obs
    #: a: the radius is H * v + a * H² / 2. A deviation from the paper, whose H * v (a = 0) leaves
    #: 52-60 % of true end points outside the circle (agents that speed up): measured on train,
    #: 2 m/s² raises the share of end points within 2 m of a goal from 55-63 % to 77-79 %, and
    #: a = 0 loses to 32 points on the constant-velocity line with no map at all.
    accel_mps2: float = 2.0
    #: Reach of a slow or stopped agent. On train, agents with H * v under 10 m end a median
    #: 12-13 m away, the 90th percentile 19-24 m (pulling away: 2 m/s plus 3 m/s² covers 19.5 m
    #: in 3 s); 20 m served them best (6 to 20 m tried).
    min_radius_m: float = 20.0
    #: Cap on the radius over H, against speed spikes from tracking glitches: 100 m at 3 s.
    max_speed_mps: float = 100.0 / 3.0
    #: λ: weight λ^(T-t) on step t of T; a step 0.5 s old weighs a third of the newest. Flat
    #: from 0.7 to 0.8 on train, worse at 0.5-0.6 (noise) and 0.9-0.95 (lags turns).
    forgetting: float = 0.8
    #: r, drivable cells drawn from the circle: more cells give the sampling of the goals more
    #: to choose from (256 < 512 < 1024 on train); 512 keeps a scene well under 1 ms.
    n_samples: int = 512
    #: Half-angle of the non-holonomic cone around the smoothed heading, degrees. The true end
    #: point is within 35-39° of the heading for 95 % of agents that move over 5 m; 45-60° tie
    #: on train, 30° is a little worse, a half-plane (90°) clearly worse.
    cone_deg: float = 45.0
    #: Angle off the heading at which a cell's claim to be a goal halves (5, 10, 15° tried).
    focus_deg: float = 10.0
    #: Steps shorter than this (metres) give no heading: a stopped car's jitter points anywhere.
    min_step_m: float = 0.05
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0.0 < self.forgetting < 1.0:
            raise ValueError(f"forgetting factor λ must be in (0, 1), got {self.forgetting}")
        if self.n_goals < 1 or self.n_samples < 1:
            raise ValueError("n_goals and n_samples must be positive")
        if not 0.0 < self.cone_deg <= 180.0 or self.focus_deg <= 0:
            raise ValueError("need 0 < cone_deg <= 180 and focus_deg > 0")
        if self.horizon_s <= 0 or self.t_obs < 2:
            raise ValueError("need horizon_s > 0 and t_obs >= 2")
        if not 0.0 < self.min_radius_m <= self.max_radius_m or self.accel_mps2 < 0:
            raise ValueError("need 0 < min_radius_m <= max_speed_mps * H and accel_mps2 >= 0")

    @property
    def max_radius_m(self) -> float:
        """The largest radius: `max_speed_mps` over H."""
        return self.max_speed_mps * self.horizon_s

    def for_task(self, task: Task) -> GoalSettings:
        """These settings with the horizon and the observed window of `task`."""
        return replace(self, horizon_s=task.seconds[1], t_obs=task.t_obs)


@dataclass(frozen=True)
class GoalResult:
    """points: (n_goals, 2) float32, metres, agent frame; heading: the smoothed heading in the
    agent frame (radians); speed m/s; radius m; fallback: one of FALLBACKS."""

    points: np.ndarray
    fallback: str
    heading: float
    speed: float
    radius: float


def _smooth(xy, valid, ts, lam, min_step):
    """Batched smoothing: xy (S, T, 2), valid (S, T), ts (S, T) -> heading (S,), speed (S,).

    Each valid step t with an earlier valid step p(t) gives one displacement, its speed
    |d| / (ts[t] - ts[p]) and, if |d| >= min_step, its unit vector; both are averaged with
    weights lam^(T-t), T the last valid step. Heading NaN where no step moved min_step.
    """
    s, t = valid.shape
    steps = np.arange(t)
    idx = np.where(valid, steps, -1)
    prev = np.concatenate([np.full((s, 1), -1), np.maximum.accumulate(idx, axis=1)[:, :-1]], 1)
    pc, rows = np.maximum(prev, 0), np.arange(s)[:, None]
    d, dt = xy - xy[rows, pc], ts - ts[rows, pc]
    seg = valid & (prev >= 0) & (dt > 0)
    last = idx.max(axis=1, keepdims=True)
    w = np.where(seg, lam ** np.clip(last - steps, 0, None).astype(np.float64), 0.0)
    dist = np.where(seg, np.hypot(d[..., 0], d[..., 1]), 0.0)
    wsum = w.sum(axis=1)
    speed_t = dist / np.where(seg, dt, 1.0)
    speed = (w * speed_t).sum(axis=1) / np.where(wsum > 0, wsum, 1.0)
    wh = np.where(dist >= min_step, w, 0.0)
    unit = d / np.where(dist > 0, dist, 1.0)[..., None]
    mean = (wh[..., None] * unit).sum(axis=1)  # unnormalised: the angle is the same
    heading = np.arctan2(mean[:, 1], mean[:, 0])
    return np.where(wh.sum(axis=1) > 0, heading, np.nan), speed


def smoothed_heading_speed(
    xy: np.ndarray,
    valid: np.ndarray,
    timestamps: np.ndarray,
    forgetting: float = 0.8,
    min_step_m: float = 0.05,
) -> tuple[float, float]:
    """The paper's forgetting-factor estimate at the last valid step of one track.

    xy (T, 2) metres, valid (T,) bool, timestamps (T,) seconds. Returns (heading, speed):
    psi_hat = sum_t λ^(T-t) psi_t / sum_t λ^(T-t) over the displacements between consecutive
    valid points. Speeds use the actual timestamps, so a gap does not read as a jump. Headings
    are averaged as unit vectors (the angle of the weighted mean vector), not as raw angles,
    which would average +179° and -179° to 0°; steps under `min_step_m` give no heading.
    heading: radians, the frame of `xy` (NaN if the track never moved `min_step_m` in one
    step); speed: m/s (0 with fewer than two valid points).
    """
    if not 0.0 < forgetting < 1.0:
        raise ValueError(f"forgetting factor λ must be in (0, 1), got {forgetting}")
    valid = np.asarray(valid, bool)
    xy = np.where(valid[:, None], np.asarray(xy, np.float64), 0.0)[None]
    ts = np.asarray(timestamps, np.float64)[None]
    h, v = _smooth(xy, valid[None], ts, forgetting, min_step_m)
    return float(h[0]), float(v[0])


def _rng(scene: Scene, seed: int) -> np.random.Generator:
    key = f"mpbench-goals:{seed}:{scene.source}:{scene.scene_id}".encode()
    return np.random.default_rng(int.from_bytes(hashlib.blake2b(key, digest_size=8).digest()))


def _cells_in_circle(dmap: DrivableMap, frame, radius: float) -> np.ndarray:
    """Agent-frame centres (N,) complex (x + iy) of the drivable cells within `radius` of the
    agent: the raster's square crop around it, one composed pixel -> agent-frame affine."""
    uv = dmap.to_pixel(frame.origin + radius * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]))
    h, w = dmap.shape
    u0, v0 = np.clip(np.floor(uv.min(axis=0)).astype(np.int64), 0, [w, h])
    u1, v1 = np.clip(np.ceil(uv.max(axis=0)).astype(np.int64), 0, [w, h])
    rows, cols = np.nonzero(dmap.raster[v0:v1, u0:u1])
    c, s = np.cos(frame.heading), np.sin(frame.heading)
    rot = np.array([[c, s], [-s, c]])
    o, du, dv, zero = dmap.to_city(np.array([[u0 + 0.5, v0 + 0.5], [1, 0], [0, 1], [0, 0]]))
    m = rot @ np.stack([du - zero, dv - zero], axis=1)
    off = rot @ (o - frame.origin)
    z = (m[0, 0] * cols + m[0, 1] * rows + off[0]) + 1j * (m[1, 0] * cols + m[1, 1] * rows + off[1])
    return z[np.abs(z) <= radius]


def _fps(z: np.ndarray, k: int, chosen: np.ndarray, start: complex, w: np.ndarray) -> np.ndarray:
    """Indices of k of the points `z` (N,) complex by weighted farthest-point sampling: each
    next point maximises w * (distance to the nearest point taken), away from the points already
    `chosen` (M,) complex; with none chosen, the first is the one nearest `start`."""
    if k >= len(z):
        return np.arange(len(z))
    out = np.empty(k, np.int64)
    first = 0
    if len(chosen):
        gap = np.abs(z[:, None] - chosen[None]).min(axis=1)
    else:
        out[0] = int(np.abs(z - start).argmin())
        gap = np.abs(z - z[out[0]])
        first = 1
    for i in range(first, k):
        out[i] = j = int((gap * w).argmax())
        np.minimum(gap, np.abs(z - z[j]), out=gap)
    return out


def _reach(speed: float, s: GoalSettings) -> float:
    r = s.horizon_s * speed + 0.5 * s.accel_mps2 * s.horizon_s**2
    return min(max(r, s.min_radius_m), s.max_radius_m)


def cv_line(heading: float, speed: float, settings: GoalSettings, n: int | None = None):
    """n (default n_goals) points (n, 2) along `heading` (agent frame, radians) at distances
    (k + 1) / n * 1.5 * the circle's radius, k = 0 .. n-1: the no-map goal points."""
    n = settings.n_goals if n is None else n
    r = _CV_REACH * _reach(speed, settings) * np.arange(1, n + 1) / n
    return np.stack([r * np.cos(heading), r * np.sin(heading)], axis=-1)


def _goals(scene, frame, dmap, heading, speed, s: GoalSettings) -> GoalResult:
    """Goal points of one scene, given its frame and its smoothed city-frame heading / speed."""
    phi = 0.0 if np.isnan(heading) else float(np.angle(np.exp(1j * (heading - frame.heading))))
    radius = _reach(speed, s)
    if dmap is None:
        return GoalResult(cv_line(phi, speed, s).astype(np.float32), "no_map", phi, speed, radius)
    cells = _cells_in_circle(dmap, frame, radius)
    if len(cells) > s.n_samples:
        cells = cells[_rng(scene, s.seed).choice(len(cells), s.n_samples, replace=False)]
    norm = np.abs(cells)
    off = np.arccos(np.clip((cells * np.exp(-1j * phi)).real / np.maximum(norm, 1e-9), -1, 1))
    weight = 1.0 / (1.0 + off / np.deg2rad(s.focus_deg))
    cone = np.deg2rad(s.cone_deg)
    levels = [off <= cone, off <= min(2 * cone, np.pi), np.ones(len(cells), bool)]
    start = np.exp(1j * phi) * min(s.horizon_s * speed, radius)
    chosen, taken, fallback = np.empty(0, complex), np.zeros(len(cells), bool), "cv"
    for name, ok in zip(FALLBACKS[:3], levels, strict=True):
        pool = np.flatnonzero(ok & ~taken)
        if len(pool):
            pick = pool[_fps(cells[pool], s.n_goals - len(chosen), chosen, start, weight[pool])]
            taken[pick] = True
            chosen = np.concatenate([chosen, cells[pick]])
            fallback = name
        if len(chosen) == s.n_goals:
            break
    pts = np.stack([chosen.real, chosen.imag], axis=-1)
    if len(pts) < s.n_goals:
        fallback, pts = "cv", np.concatenate([pts, cv_line(phi, speed, s, s.n_goals - len(pts))])
    return GoalResult(pts.astype(np.float32), fallback, phi, speed, radius)


def _maps_for(scenes: list[Scene], maps) -> list[DrivableMap | None]:
    if maps is None:
        return [None] * len(scenes)
    if hasattr(maps, "lookup"):
        return [maps.lookup(sc).map for sc in scenes]
    out = list(maps)
    if len(out) != len(scenes):
        raise ValueError(f"{len(out)} maps for {len(scenes)} scenes")
    return out


def goal_results(
    scenes: list[Scene], maps=None, settings: GoalSettings | None = None
) -> list[GoalResult]:
    """GoalResult per scene. maps: a provider (`lookup(scene).map`, as `open_maps` gives), a
    list of DrivableMap or None per scene, or None for no maps. Heading and speed are smoothed
    for all scenes at once; the crops and draws are per scene."""
    s = settings or GoalSettings()
    if not scenes:
        return []
    dmaps = _maps_for(scenes, maps)
    t = min(max(sc.t_obs for sc in scenes), s.t_obs)
    n_s = len(scenes)
    xy, valid, ts = np.zeros((n_s, t, 2)), np.zeros((n_s, t), bool), np.zeros((n_s, t))
    for i, sc in enumerate(scenes):  # right-aligned, so that the last observed steps line up
        n = min(sc.t_obs, t)
        window = slice(sc.t_obs - n, sc.t_obs)
        ok = sc.valid[sc.focal, window]
        xy[i, t - n :] = np.where(ok[:, None], sc.xy[sc.focal, window], 0.0)
        valid[i, t - n :] = ok
        ts[i, t - n :] = sc.timestamps[window]
    heading, speed = _smooth(xy, valid, ts, s.forgetting, s.min_step_m)
    return [
        _goals(sc, sc.frame(), m, float(h), float(v), s)
        for sc, m, h, v in zip(scenes, dmaps, heading, speed, strict=True)
    ]


def goal_result(
    scene: Scene, dmap: DrivableMap | None, settings: GoalSettings | None = None
) -> GoalResult:
    """The GoalResult of one scene (points, fallback, heading, speed, radius)."""
    return goal_results([scene], [dmap], settings)[0]


def goal_points(
    scene: Scene, dmap: DrivableMap | None, settings: GoalSettings | None = None
) -> np.ndarray:
    """(n_goals, 2) float32 goal points of one scene, metres, in the focal agent's frame."""
    return goal_result(scene, dmap, settings).points


def goal_points_batch(
    scenes: list[Scene], maps=None, settings: GoalSettings | None = None
) -> np.ndarray:
    """(S, n_goals, 2) float32 goal points, each scene in its focal agent's frame; `maps` as
    for `goal_results`."""
    s = settings or GoalSettings()
    res = goal_results(scenes, maps, s)
    if not res:
        return np.zeros((0, s.n_goals, 2), np.float32)
    return np.stack([r.points for r in res])
