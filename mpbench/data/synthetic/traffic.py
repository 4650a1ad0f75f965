"""Traffic on a synthetic world: lane-following vehicles, vectorised over every agent of a batch.

Each vehicle has a route through the lane graph (a random choice of left / straight / right at
each intersection), IDM car-following towards a desired speed that drifts (an Ornstein-Uhlenbeck
factor) and slows for curves, stops at red signals and stop signs or behind stopped cars, and
moves by a kinematic bicycle model steered (pure pursuit) at a look-ahead point on its route.
Positions: float64 metres, city frame; speeds m/s; headings radians. `simulate` runs any set of
vehicles (of many scenes at once: they never interact across scenes); `scenes.make_scenes`
composes whole scenes around it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mpbench.data.synthetic import libm
from mpbench.data.synthetic.world import ROAD, World


@dataclass(frozen=True)
class DriverSettings:
    route_lanes: int = 14  #: lanes in a pre-drawn route (enough for ~12 s at 30 m/s)
    pace_median: float = 1.05  #: desired speed / the road's limit, lognormal across drivers
    pace_sigma: float = 0.15
    ou_sigma: float = 0.1  #: desired-speed factor drift (relative), stationary std
    ou_tau_s: float = 4.0
    headway_s: tuple[float, float] = (1.0, 2.0)
    accel_ms2: tuple[float, float] = (0.7, 1.6)  #: IDM maximum acceleration
    decel_ms2: tuple[float, float] = (1.5, 2.5)  #: IDM comfortable deceleration
    decel_max_ms2: float = 7.0  #: hardest braking; a red signal closer than this allows is run
    min_gap_m: float = 2.0
    length_m: float = 4.6
    wheelbase_m: float = 2.8
    lookahead_s: float = 0.6  #: pure-pursuit look-ahead = clip(lookahead_s * v + 3 m, 4, 20)
    max_steer_rad: float = 0.6
    green_share: float = 0.45  #: of a signal cycle, per phase group (the rest is all-red)
    stop_setback_m: float = 1.5  #: where vehicles stop before the end of the lane
    stopped_within_m: float = 3.0  #: at a stop sign, a vehicle this near the line, and slower
    stopped_ms: float = 0.5  #: than this, has stopped and may go
    curve_probe_m: tuple[float, ...] = (0.0, 5.0, 10.0, 20.0, 35.0, 50.0)


DEFAULT_DRIVERS = DriverSettings()


@dataclass
class Vehicles:
    """Initial state and parameters of V vehicles (all arrays (V,) unless said).

    scene: the batch index of each vehicle's scene (vehicles of different scenes never interact);
    route: (V, K) lane ids, route[:, 0] the starting lane; s: metres along it; v: m/s.
    pace (desired speed / speed limit), headway, accel, decel: driver parameters;
    ou: (V, steps) standard normal draws.
    """

    scene: np.ndarray
    route: np.ndarray
    s: np.ndarray
    v: np.ndarray
    pace: np.ndarray
    headway: np.ndarray
    accel: np.ndarray
    decel: np.ndarray
    ou: np.ndarray


def draw_routes(world: World, lanes: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Routes (V, K) from starting lanes (V,), choosing successors by uniforms u (V, K - 1)."""
    route = np.empty((len(lanes), u.shape[1] + 1), np.int64)
    route[:, 0] = lanes
    for k in range(u.shape[1]):
        cur = route[:, k]
        pick = (u[:, k, None] > world.succ_p[cur]).sum(axis=1)
        route[:, k + 1] = world.succ[cur, np.minimum(pick, world.succ.shape[1] - 1)]
    return route


def draw_drivers(rng: np.random.Generator, n: int, steps: int, d: DriverSettings) -> dict:
    """Driver parameters of n vehicles and their desired-speed drift draws (n, steps)."""
    return {
        "pace": d.pace_median * libm.exp(d.pace_sigma * rng.standard_normal(n)),
        "headway": rng.uniform(*d.headway_s, n),
        "accel": rng.uniform(*d.accel_ms2, n),
        "decel": rng.uniform(*d.decel_ms2, n),
        "ou": rng.standard_normal((n, steps)),
    }


def point_at(world: World, lane: np.ndarray, s: np.ndarray):
    """Position (..., 2), heading (...) and curve speed limit (...) at s metres along lanes."""
    f = s / world.ds[lane]
    k = np.clip(np.floor(f), 0, world.n[lane] - 2).astype(np.int64)
    frac = np.clip(f - k, 0.0, 1.0)[..., None]
    i = world.off[lane] + k
    p = world.pts[i] * (1 - frac) + world.pts[i + 1] * frac
    return p, world.heading[i], world.vlim[i]


def locate(world: World, route: np.ndarray, r: np.ndarray, s: np.ndarray, hops: int = 3):
    """(lane, s on that lane) of points s metres past the start of route lane r; shapes of s.

    route: (V, K); r: (V,) or broadcastable to s; beyond the route's end, the last lane is
    extended (positions clip to its end)."""
    r = np.broadcast_to(r, s.shape).copy()
    rows = np.broadcast_to(np.arange(len(route)).reshape(-1, *([1] * (s.ndim - 1))), s.shape)
    s = s.copy()
    lane = route[rows, r]
    for _ in range(hops):
        over = (s > world.length[lane]) & (r < route.shape[1] - 1)
        if not over.any():
            break
        s = np.where(over, s - world.length[lane], s)
        r = r + over
        lane = route[rows, r]
    return lane, s


def _leaders(world: World, veh_scene, route, r, lane, s, v, d: DriverSettings):
    """Gap (V,) metres to the vehicle ahead on this lane or the next two of the route, and its
    speed (V,); inf / 0 where there is none."""
    n_lanes = world.n_lanes
    key = veh_scene * n_lanes + lane
    order = np.lexsort((s, key))
    ks, ss = key[order], s[order]
    gap = np.full(len(s), np.inf)
    vlead = np.zeros(len(s))
    same = np.zeros(len(s), bool)
    same[order[:-1]] = ks[1:] == ks[:-1]
    nxt = np.empty(len(s), np.int64)
    nxt[order[:-1]] = order[1:]
    i = np.flatnonzero(same)
    gap[i] = s[nxt[i]] - s[i] - d.length_m
    vlead[i] = v[nxt[i]]
    ahead = world.length[lane] - s  # distance to the end of the current lane
    rows = np.arange(len(s))
    for hop in (1, 2):
        todo = np.flatnonzero(~np.isfinite(gap) & (r + hop < route.shape[1]))
        if len(todo) == 0:
            break
        nl = route[rows[todo], r[todo] + hop]
        k2 = veh_scene[todo] * n_lanes + nl
        pos = np.searchsorted(ks, k2)
        hit = (pos < len(ks)) & (ks[np.minimum(pos, len(ks) - 1)] == k2)
        j = order[np.minimum(pos, len(ks) - 1)]
        t, j = todo[hit], j[hit]
        gap[t] = ahead[t] + ss[pos[hit]] - d.length_m
        vlead[t] = v[j]
        ahead[todo] += world.length[nl]
    return gap, vlead


def _red(world: World, lane, t_scene, sig_off, d: DriverSettings) -> np.ndarray:
    """(V,) bool: the lane ends at a signal that is not green for it at scene time t_scene (V,)."""
    group = world.group[lane]
    node = np.maximum(world.end_node[lane], 0)
    cyc = world.cycle_s[node]
    phase = ((t_scene + sig_off[np.arange(len(lane)), node]) % cyc) / cyc
    green = np.where(
        group == 0, phase < d.green_share, (phase >= 0.5) & (phase < 0.5 + d.green_share)
    )
    return (group >= 0) & (world.kind[lane] == ROAD) & ~green


def simulate(
    world: World,
    veh: Vehicles,
    dts: np.ndarray,
    sig_off: np.ndarray,
    record_from: int,
    d: DriverSettings = DEFAULT_DRIVERS,
) -> tuple[np.ndarray, np.ndarray]:
    """Run the vehicles through dts (V, S) seconds per step; positions (V, S + 1 - record_from, 2)
    and speeds (V, same) from step `record_from` on (step 0 is the initial state).

    sig_off: (V, J) seconds, each vehicle's scene's offset of every intersection's signal cycle.
    """
    route, r, s, v = veh.route, np.zeros(len(veh.s), np.int64), veh.s.copy(), veh.v.copy()
    rows = np.arange(len(s))
    lane = route[:, 0].copy()
    p, h, _ = point_at(world, lane, s)
    x, y, th = p[:, 0].copy(), p[:, 1].copy(), h.copy()
    factor = np.ones(len(s))
    stopped = np.full(len(s), -1)  # the lane whose stop sign each vehicle has stopped at
    t_scene = np.zeros(len(s))
    probes = np.asarray(d.curve_probe_m)
    out_xy, out_v = [], []
    sqrt_ab = np.sqrt(veh.accel * veh.decel)
    for step in range(dts.shape[1] + 1):
        if step >= record_from:
            out_xy.append(np.stack([x, y], axis=1))
            out_v.append(v.copy())
        if step == dts.shape[1]:
            break
        dt = dts[:, step]
        # Desired speed: the driver's own, drifting, and slowed ahead of curves.
        a_ou = dt / d.ou_tau_s
        factor += (1 - factor) * a_ou + d.ou_sigma * np.sqrt(2 * a_ou) * veh.ou[:, step]
        ld = np.clip(d.lookahead_s * v + 3.0, 4.0, 20.0)
        dist = np.concatenate([probes[None].repeat(len(s), 0), ld[:, None]], axis=1)
        pl, ps = locate(world, route, r[:, None], s[:, None] + dist)
        pts, _, vl = point_at(world, pl, ps)
        v_curve = np.sqrt(vl[:, :-1] ** 2 + 2 * veh.decel[:, None] * probes[None]).min(axis=1)
        v0 = world.limit[lane] * veh.pace * np.maximum(factor, 0.3)
        v_des = np.maximum(np.minimum(v0, v_curve), 0.5)
        # Car following (IDM) behind the leader or a red signal's stop line.
        gap, vlead = _leaders(world, veh.scene, route, r, lane, s, v, d)
        stop = world.length[lane] - s - d.stop_setback_m
        sign = world.stop_sign[lane] & (stopped != lane)
        halt = _red(world, lane, t_scene, sig_off, d) | sign
        halt &= v * v / (2 * d.decel_max_ms2) < stop + 1  # else too late to stop: go on
        stopped = np.where(sign & (stop < d.stopped_within_m) & (v < d.stopped_ms), lane, stopped)
        use_stop = halt & (stop < gap)
        gap = np.where(use_stop, stop, gap)
        vlead = np.where(use_stop, 0.0, vlead)
        s_star = d.min_gap_m + np.maximum(0, v * veh.headway + v * (v - vlead) / (2 * sqrt_ab))
        inter = np.where(np.isfinite(gap), (s_star / np.maximum(gap, 0.1)) ** 2, 0.0)
        acc = veh.accel * (1 - libm.power(v / v_des, 4) - inter)
        acc = np.clip(acc, -d.decel_max_ms2 * 1.3, veh.accel)
        v_new = np.maximum(v + acc * dt, 0.0)
        # Kinematic bicycle, steered at the look-ahead point (pure pursuit).
        la = pts[:, -1]
        alpha = libm.arctan2(la[:, 1] - y, la[:, 0] - x) - th
        steer = np.clip(
            libm.arctan2(2 * d.wheelbase_m * np.sin(alpha), ld), -d.max_steer_rad, d.max_steer_rad
        )
        v_mid = 0.5 * (v + v_new)
        th_mid = th + 0.5 * v_mid / d.wheelbase_m * libm.tan(steer) * dt
        x = x + v_mid * np.cos(th_mid) * dt
        y = y + v_mid * np.sin(th_mid) * dt
        th = th + v_mid / d.wheelbase_m * libm.tan(steer) * dt
        v = v_new
        t_scene = t_scene + dt
        # Progress along the route: advance, then project onto the lane.
        s = s + v_mid * dt
        for _ in range(2):
            p, hh, _ = point_at(world, lane, s)
            s = s + (x - p[:, 0]) * np.cos(hh) + (y - p[:, 1]) * np.sin(hh)
            over = (s > world.length[lane]) & (r < route.shape[1] - 1)
            s = np.where(over, s - world.length[lane], s)
            r = r + over
            lane = route[rows, r]
        s = np.maximum(s, 0.0)
    return np.stack(out_xy, axis=1), np.stack(out_v, axis=1)
