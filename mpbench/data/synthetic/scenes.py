"""Whole synthetic scenes: traffic around a focal agent, as a sensor car would have recorded it.

A scene is centred on an intersection approach. Moving vehicles are placed on lanes near it and
simulated (`traffic.simulate`) with parked cars at the kerb and pedestrians on the pavements;
the focal agent is the moving vehicle nearest the centre when observation ends, observed at every
step, as Argoverse 1's AGENT; the AV is a car near it (moving, or parked). The others are seen as
a tracker sees them: within the sensor's range of the AV, for a window of the scene (tracks start
and end), with dropped runs of detections, position noise growing with range, occasional
outliers, and timestamps that jitter and, in some scenes, slow down for a stretch.

Every random draw of a scene comes from its own seed, so a scene does not depend on the others
simulated with it. A scene is of any length up to 11 s (`settings_for`): Argoverse 1's (20
observed + 30 future steps) is modelled on the Argoverse 1 sample (`DEFAULT_SCENES`, calibrated in
`calibration.py`); every other on Argoverse 2, the 11 s dataset (`AV2_SCENES`): steps of exactly
0.1 s, smoothed tracks without gaps that last at least 1 s, Argoverse 2's object types, track
categories and ids.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from mpbench.core.scene import (
    FOCAL_TRACK,
    NO_CATEGORY,
    SCORED_TRACK,
    TRACK_FRAGMENT,
    UNSCORED_TRACK,
    Scene,
)
from mpbench.data.synthetic import libm
from mpbench.data.synthetic.traffic import (
    DEFAULT_DRIVERS,
    DriverSettings,
    Vehicles,
    draw_drivers,
    draw_routes,
    point_at,
    simulate,
)
from mpbench.data.synthetic.world import World
from mpbench.maps.cities import SYNTHETIC

AV2_AV_ID = "AV"  #: the recording car's track id in Argoverse 2 files


@dataclass(frozen=True)
class SceneSettings:
    """How a scene is composed and observed; defaults calibrated on the Argoverse 1 sample."""

    t_obs: int = 20
    t_fut: int = 30
    dt_s: float = 0.1
    warmup_steps: int = 40  #: simulated before the first recorded step, warmup_dt_s each
    warmup_dt_s: float = 0.2
    agents_median: float = 33.0  #: tracks per scene when not fixed: lognormal, clipped
    agents_sigma: float = 0.58
    agents_range: tuple[int, int] = (5, 183)
    parked_share: float = 0.35  #: of the tracks beside the focal agent and the AV
    walking_share: float = 0.2
    min_simulated: int = 10  #: moving vehicles simulated even when fewer are reported
    #: Moving vehicles simulated per one reported; those reported are the nearest the AV, by
    #: distance at the first step ("start") or median distance over the scene ("scene").
    moving_simulated: float = 1.0
    nearest_by: str = "start"
    place_radius_m: float = 75.0  #: vehicles are placed this near the scene's centre, at least
    place_scale_m: float = 40.0  #: placement weight exp(-distance / scale)
    centre_m: tuple[float, float] = (0.0, 100.0)  #: the centre's distance before a stop line
    focal_min_speed_ms: float = 2.0  #: the focal agent's mean speed, at least
    av_parked_share: float = 0.2
    av_distance_m: float = 25.0  #: median AV - focal distance
    sensor_range_m: tuple[float, float] = (80.0, 140.0)  #: per track
    full_track_share: float = 0.35  #: tracks not cut to a window (still range-limited)
    window_median_steps: float = 50.0  #: other tracks: how long they stay tracked
    window_sigma: float = 0.9
    hole_share: float = 0.05  #: tracks with a dropped run of detections
    hole_steps: tuple[int, int] = (1, 5)
    noise_m: float = 0.045  #: median per-track position noise (std, each axis)
    noise_sigma: float = 0.7  #: its lognormal spread across tracks
    noise_range_m: float = 100.0  #: noise grows by (1 + distance / this) away from the AV
    av_noise_m: float = 0.01  #: the AV localises itself far better than it tracks others
    outlier_p: float = 0.03  #: per detection
    outlier_m: float = 0.8
    irregular_share: float = 0.24  #: scenes with a stretch of slow sensor steps
    jitter_s: float = 0.004  #: timestamp jitter of a regular step
    walk_speed_ms: tuple[float, float] = (0.8, 1.8)
    t0_s: float = 315_970_000.0  #: first timestamps near Argoverse 1's (GPS seconds)
    #: 0: tracks as a raw tracker gives them (Argoverse 1: fragments of any length, with gaps);
    #: N: as Argoverse 2's, each bridged over its gaps and seen for at least N steps.
    min_track_steps: int = 0
    #: "av1": AGENT / AV / OTHERS, UUID track ids, no categories, the AV first. "av2": Argoverse
    #: 2's object types (vehicle, pedestrian), track categories and numeric ids, the AV last.
    labels: str = "av1"
    scored_range_m: float = 30.0  #: av2 labels: a track seen throughout this near the AV is scored


DEFAULT_SCENES = SceneSettings()
#: Scenes of other lengths than Argoverse 1's, modelled on Argoverse 2's. The three real scenarios
#: with futures in ../shared hold 40, 58 and 73 tracks, every one within 150 m of the AV; 7 % of
#: the other tracks are seen throughout, the rest are fragments of 10 to 105 steps (median 28)
#: without gaps, 38 % of the steps seen in all; focal acceleration has a median of 0.9 m/s², as
#: smoothed tracks give; timestamps are exactly 0.1 s apart. Over 11 s traffic disperses more
#: than over 5 s, so twice the moving vehicles are simulated and those nearest the AV reported.
AV2_SCENES = replace(
    DEFAULT_SCENES,
    t_obs=50,
    t_fut=60,
    agents_median=55.0,
    moving_simulated=2.0,
    nearest_by="scene",
    sensor_range_m=(100.0, 160.0),
    full_track_share=0.12,
    window_median_steps=45.0,
    window_sigma=0.8,
    hole_share=0.0,
    noise_m=0.0015,
    av_noise_m=0.001,
    outlier_p=0.0,
    irregular_share=0.0,
    jitter_s=0.0,
    min_track_steps=10,
    labels="av2",
)


def settings_for(t_obs: int, t_fut: int) -> SceneSettings:
    """How scenes of t_obs observed and t_fut future steps are made: Argoverse 1's size as the
    Argoverse 1 sample (`DEFAULT_SCENES`), any other as Argoverse 2 (`AV2_SCENES`)."""
    if (t_obs, t_fut) == (DEFAULT_SCENES.t_obs, DEFAULT_SCENES.t_fut):
        return DEFAULT_SCENES
    return replace(AV2_SCENES, t_obs=t_obs, t_fut=t_fut)


@dataclass
class _Plan:
    """One scene before simulation: its vehicles, parked cars, walkers, signals and clock."""

    scene_id: str
    rng: np.random.Generator  #: continues into the observation model after the simulation
    n_agents: int
    n_moving: int  #: moving vehicles reported beside the focal agent and the AV
    lanes: np.ndarray  #: (n_sim,) starting lanes; vehicle 0 sits at the scene's centre
    s: np.ndarray
    drivers: dict
    route_u: np.ndarray  #: (n_sim, K - 1) uniforms choosing each route
    v: np.ndarray
    sig_off: np.ndarray  #: (J,) s
    dts: np.ndarray  #: (T - 1,) s, the sensor's steps
    spots: np.ndarray  #: parking spot indices (one of them the AV's, if it is parked)
    av_parked: bool
    walk: np.ndarray  #: walking-path point indices
    walk_v: np.ndarray  #: (n_walk, 2) m/s velocities
    centre: np.ndarray  #: (2,) m: the focal agent is the moving vehicle nearest it at t_obs
    t0: float


def _pick_near(rng, dist: np.ndarray, ok: np.ndarray, k: int, st: SceneSettings) -> np.ndarray:
    """k distinct indices where `ok`, preferring small `dist` (weight exp(-dist / scale)); the
    search radius grows until there is room. Fewer than k only if the world has fewer."""
    if k <= 0:
        return np.zeros(0, np.int64)
    radius = st.place_radius_m
    while True:
        cand = np.flatnonzero(ok & (dist < radius))
        if len(cand) >= 1.5 * k or radius > 1e4:
            break
        radius *= 1.3
    k = min(k, len(cand))
    keys = -dist[cand] / st.place_scale_m + rng.gumbel(size=len(cand))
    return np.sort(cand[np.argsort(-keys, kind="stable")[:k]])


def _sensor_steps(rng, st: SceneSettings) -> np.ndarray:
    """(T - 1,) s: regular 10 Hz steps with jitter, and in some scenes a stretch of slow ones."""
    n = st.t_obs + st.t_fut - 1
    dts = st.dt_s + st.jitter_s * np.clip(rng.standard_normal(n), -3, 3)
    if rng.random() < st.irregular_share:
        k0, m = rng.integers(0, n), rng.integers(5, n + 1)
        slow = 1.45 + 0.3 * min(libm.exp(0.7 * rng.standard_normal()), 5.0)  # 1.5x to 3x
        dts[k0 : k0 + m] = st.dt_s * slow * (1 + 0.08 * rng.standard_normal(len(dts[k0 : k0 + m])))
    return dts


def _plan(world: World, scene_id: str, seed, n_agents, st: SceneSettings, d: DriverSettings):
    rng = np.random.default_rng(seed)
    if n_agents is None:
        n = st.agents_median * libm.exp(st.agents_sigma * rng.standard_normal())
        n_agents = int(np.clip(round(n), *st.agents_range))
    n_others = max(n_agents - 2, 0)
    n_park = round(st.parked_share * n_others)
    n_walk = round(st.walking_share * n_others)
    av_parked = n_agents >= 2 and rng.random() < st.av_parked_share
    approach = world.approach_lanes()
    lc = int(approach[rng.integers(len(approach))])
    sc = max(world.length[lc] - rng.uniform(*st.centre_m), 0.0)
    centre = point_at(world, np.array([lc]), np.array([sc]))[0][0]

    park_d, walk_d = np.hypot(*(world.park_xy - centre).T), np.hypot(*(world.walk_xy - centre).T)
    spots = _pick_near(rng, park_d, park_d >= 0, n_park + av_parked, st)
    av_parked = bool(av_parked and len(spots))
    n_walk += n_park - (len(spots) - av_parked)  # a world short of parking: more walkers
    walk = _pick_near(rng, walk_d, walk_d >= 0, n_walk, st)
    n_moving = n_others - (len(spots) - av_parked) - len(walk)
    n_sim = max(round(st.moving_simulated * n_moving) + 2, st.min_simulated)
    slot_d = np.hypot(*(world.slot_xy - centre).T)
    free = ~((world.slot_lane == lc) & (np.abs(world.slot_s - sc) < world.settings.slot_m))
    idx = _pick_near(rng, slot_d, free, n_sim - 1, st)
    if len(idx) < n_sim - 1:
        raise ValueError(f"the world has room for {len(idx) + 1} moving vehicles, not {n_sim}")
    drivers = draw_drivers(rng, n_sim, st.warmup_steps + st.t_obs + st.t_fut - 1, d)
    lanes = np.concatenate([[lc], world.slot_lane[idx]])
    walk_h = world.walk_heading[walk] + np.pi * (rng.random(len(walk)) < 0.5)
    walk_speed = rng.uniform(*st.walk_speed_ms, len(walk)) * (rng.random(len(walk)) > 0.3)
    return _Plan(
        scene_id=scene_id,
        rng=rng,
        n_agents=n_agents,
        n_moving=n_moving,
        lanes=lanes,
        s=np.concatenate([[sc], world.slot_s[idx]]),
        drivers=drivers,
        route_u=rng.random((n_sim, d.route_lanes - 1)),
        v=world.limit[lanes] * drivers["pace"] * rng.uniform(0.7, 1.0, n_sim),
        sig_off=rng.random(len(world.node_xy)) * world.cycle_s,
        dts=_sensor_steps(rng, st),
        spots=spots,
        av_parked=av_parked,
        walk=walk,
        walk_v=walk_speed[:, None] * np.stack([np.cos(walk_h), np.sin(walk_h)], axis=1),
        centre=centre,
        t0=st.t0_s + rng.uniform(0, 1e5),
    )


def _observe(rng, true_xy: np.ndarray, av_xy: np.ndarray, st: SceneSettings) -> np.ndarray:
    """Validity (A, T) of other tracks at true positions (A, T, 2) seen from the AV (T, 2): in
    the track's sensor range, within its tracked window, less a dropped run; >= 1 step each."""
    a, t = true_xy.shape[:2]
    dist = np.hypot(*(true_xy - av_xy[None]).transpose(2, 0, 1))
    valid = dist < rng.uniform(*st.sensor_range_m, a)[:, None]
    length = np.clip(
        np.rint(st.window_median_steps * libm.exp(st.window_sigma * rng.standard_normal(a))), 1, t
    )
    start = rng.integers(-length + 1, t)
    steps = np.arange(t)
    window = (steps >= start[:, None]) & (steps < (start + length)[:, None])
    valid &= window | (rng.random(a) < st.full_track_share)[:, None]
    holes = np.flatnonzero(rng.random(a) < st.hole_share)
    h0, hn = rng.integers(1, t - 1, len(holes)), rng.integers(*st.hole_steps, len(holes))
    for i, k, n in zip(holes, h0, hn, strict=True):
        valid[i, k : k + n] = False
    empty = np.flatnonzero(~valid.any(axis=1))
    near = dist[empty].argmin(axis=1)
    for i, k in zip(empty, near, strict=True):
        valid[i, max(k - 1, 0) : k + 2] = True
    return _bridged(valid, st.min_track_steps) if st.min_track_steps else valid


def _bridged(valid: np.ndarray, min_steps: int) -> np.ndarray:
    """Validity (A, T) as a smoothing tracker reports it: each track from its first to its last
    step, and a track shorter than min_steps lengthened about its middle (within the scene)."""
    t = valid.shape[1]
    n = min(min_steps, t)
    first = valid.argmax(axis=1)
    last = t - 1 - valid[:, ::-1].argmax(axis=1)
    short = last - first + 1 < n
    start = np.where(short, np.clip((first + last + 1 - n) // 2, 0, t - n), first)
    end = np.where(short, start + n, last + 1)
    steps = np.arange(t)
    return (steps >= start[:, None]) & (steps < end[:, None])


def _compose(world: World, p: _Plan, xy_v: np.ndarray, v_v: np.ndarray, st: SceneSettings):
    """The Scene of a plan, from its vehicles' simulated positions (n_sim, T, 2) and speeds."""
    rng, last = p.rng, st.t_obs - 1
    speed = v_v.mean(axis=1)
    moving = np.flatnonzero(speed >= st.focal_min_speed_ms)
    if len(moving):  # the moving vehicle nearest the scene's centre when observation ends
        focal = int(moving[np.hypot(*(xy_v[moving, last] - p.centre).T).argmin()])
    else:
        focal = int(speed.argmax())
    rest = np.delete(np.arange(len(xy_v)), focal)
    spots = p.spots
    t = np.concatenate([[0.0], np.cumsum(p.dts)])
    parked = world.park_xy[spots][:, None] + 0.2 * rng.standard_normal((len(spots), 1, 2))
    parked = np.broadcast_to(parked, (len(spots), len(t), 2))
    tracks = [xy_v[focal][None]]
    if p.n_agents >= 2:
        target = st.av_distance_m * libm.exp(0.5 * rng.standard_normal())
        if p.av_parked:  # the spot nearest the target distance from the focal agent
            d_sp = np.hypot(*(parked[:, last] - xy_v[focal, last]).T)
            pick = int(np.abs(d_sp - target).argmin())
            av_xy, parked = parked[pick], np.delete(parked, pick, axis=0)
        else:
            d_av = np.hypot(*(xy_v[rest, last] - xy_v[focal, last]).T)
            pick = int((-np.abs(d_av - target) / 10 + rng.gumbel(size=len(rest))).argmax())
            av_xy, rest = xy_v[rest[pick]], np.delete(rest, pick)
        if st.nearest_by == "start":
            d_rest = np.hypot(*(xy_v[rest, 0] - av_xy[0]).T)
        else:
            d_rest = np.median(np.hypot(*(xy_v[rest] - av_xy[None]).transpose(2, 0, 1)), axis=1)
        rest = rest[np.argsort(d_rest, kind="stable")[: p.n_moving]]
        walkers = world.walk_xy[p.walk][:, None] + p.walk_v[:, None] * t[None, :, None]
        others = np.concatenate([xy_v[rest], parked, walkers])
        tracks = [av_xy[None], tracks[0], others]
    true_xy = np.concatenate(tracks)
    walking = np.zeros(len(true_xy), bool)  # (A,): pedestrians, the rest are vehicles
    if p.n_agents >= 2:
        walking[len(true_xy) - len(p.walk) :] = True
    a = len(true_xy)
    valid = np.ones(true_xy.shape[:2], bool)
    sensor = true_xy[0]
    if a > 2:
        valid[2:] = _observe(rng, true_xy[2:], sensor, st)
        order = np.r_[0, 1, np.argsort(valid[2:].argmax(axis=1), kind="stable") + 2]
        true_xy, valid, walking = true_xy[order], valid[order], walking[order]
    dist = np.median(np.hypot(*(true_xy - sensor[None]).transpose(2, 0, 1)), axis=1)
    spread = libm.exp(st.noise_sigma * rng.standard_normal(a))
    sigma = st.noise_m * spread * (1 + dist / st.noise_range_m)
    if p.n_agents >= 2:
        sigma[0] = st.av_noise_m
    noise = sigma[:, None, None] * rng.standard_normal(true_xy.shape)
    out = rng.random(true_xy.shape[:2]) < st.outlier_p
    noise[out] += st.outlier_m * rng.standard_normal((int(out.sum()), 2))
    xy = np.where(valid[..., None], true_xy + noise, np.nan)
    base = int(rng.integers(1, 10**8)) * 1000
    if st.labels == "av2":
        labels = _av2_labels(true_xy, valid, walking, p.n_agents >= 2, base, st)
    else:
        labels = _av1_labels(a, p.n_agents >= 2, base)
    order, ids, types, categories, focal, av = labels
    return Scene(
        source="synthetic",
        scene_id=p.scene_id,
        city=SYNTHETIC,
        xy=xy[order],
        valid=valid[order],
        t_obs=st.t_obs,
        track_ids=np.asarray(ids),
        object_types=types,
        categories=categories,
        focal=focal,
        av=av,
        timestamps=p.t0 + t,
        dt=st.dt_s,
        map_ref=f"synthetic:seed={world.seed}",
    )


def _av1_labels(a: int, has_av: bool, base: int):
    """Argoverse 1's labels of a scene's A tracks (the AV, if any, then the focal agent, then the
    others): (order, track ids, object types, categories, focal, av); the order is unchanged."""
    ids = [f"00000000-0000-0000-0000-{base + k:012d}" for k in range(a)]
    types = np.full(a, "OTHERS", dtype="<U6")
    if has_av:
        ids[0] = "00000000-0000-0000-0000-000000000000"
        types[0], types[1] = "AV", "AGENT"
    else:
        types[0] = "AGENT"
    categories = np.full(a, NO_CATEGORY, np.int8)
    return np.arange(a), ids, types, categories, int(has_av), 0 if has_av else -1


def _av2_labels(true_xy, valid, walking, has_av: bool, base: int, st: SceneSettings):
    """Argoverse 2's labels of the tracks true_xy (A, T, 2), in the order its files list them:
    numeric ids ascending (the focal agent's first), the AV last as "AV". Categories: the focal
    agent's, the AV unscored, a track seen throughout scored within `scored_range_m` of the AV
    (median distance) and unscored beyond, every other a fragment. Returns what `_av1_labels` does.
    """
    a = len(true_xy)
    categories = np.where(valid.all(axis=1), UNSCORED_TRACK, TRACK_FRAGMENT).astype(np.int8)
    if has_av:
        dist = np.median(np.hypot(*(true_xy - true_xy[0]).transpose(2, 0, 1)), axis=1)
        categories[(categories == UNSCORED_TRACK) & (dist <= st.scored_range_m)] = SCORED_TRACK
        categories[0] = UNSCORED_TRACK
    order = np.r_[1:a, 0] if has_av else np.arange(a)
    categories = categories[order]
    categories[0] = FOCAL_TRACK
    ids = [str(base + k) for k in range(a)]
    if has_av:
        ids[-1] = AV2_AV_ID
    types = np.where(walking[order], "pedestrian", "vehicle")
    return order, ids, types, categories, 0, a - 1 if has_av else -1


def make_scenes(
    world: World,
    requests: list[tuple[str, tuple[int, ...], int | None]],
    st: SceneSettings = DEFAULT_SCENES,
    d: DriverSettings = DEFAULT_DRIVERS,
) -> list[Scene]:
    """Scenes for (scene_id, seed, agents or None) requests, simulated together in one batch.

    A scene depends on its seed (any `np.random.default_rng` seed), its agent count and the
    world; `agents` None draws the count as the real data's (5 to 183, median 33)."""
    plans = [_plan(world, sid, seed, n, st, d) for sid, seed, n in requests]
    sizes = [len(p.lanes) for p in plans]
    scene = np.repeat(np.arange(len(plans)), sizes)
    cat = np.concatenate
    u = cat([p.route_u for p in plans])
    veh = Vehicles(
        scene=scene,
        route=draw_routes(world, cat([p.lanes for p in plans]), u),
        s=cat([p.s for p in plans]),
        v=cat([p.v for p in plans]),
        **{
            k: cat([p.drivers[k] for p in plans])
            for k in ("pace", "headway", "accel", "decel", "ou")
        },
    )
    warm = np.full(st.warmup_steps, st.warmup_dt_s)
    dts = np.stack([cat([warm, p.dts]) for p in plans])[scene]
    sig_off = np.stack([p.sig_off for p in plans])[scene]
    xy, v = simulate(world, veh, dts, sig_off, st.warmup_steps, d)
    ends = np.cumsum(sizes)
    return [
        _compose(world, p, xy[e - n : e], v[e - n : e], st)
        for p, e, n in zip(plans, ends, sizes, strict=True)
    ]
