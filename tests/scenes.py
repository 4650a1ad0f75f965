"""Scenes built in code, and how tests compare them."""

from __future__ import annotations

import numpy as np

from mpbench.core.scene import NO_CATEGORY, Scene

T_OBS, T_FUT, DT = 20, 30, 0.1
#: Argoverse 1-like city-frame coordinates: thousands of metres, where float32 rounds to ~0.5 mm.
CITY_ORIGINS = [(4123.4567891, 1987.6543219), (-3999.25, 4200.125), (250.0, -4800.5)]


def make_scene(
    n_agents: int = 3,
    t_obs: int = T_OBS,
    t_fut: int = T_FUT,
    *,
    focal: int = 0,
    origin: tuple[float, float] = CITY_ORIGINS[0],
    seed: int = 0,
    timestamps: np.ndarray | None = None,
    with_gaps: bool = True,
    scene_id: str = "s",
) -> Scene:
    """A scene of agents driving straight lines near `origin` (city frame, metres).

    The focal agent is valid at every step; with `with_gaps`, the others appear late, vanish
    early or have a hole, and their invalid entries are NaN.
    """
    rng = np.random.default_rng(seed)
    t = t_obs + t_fut
    start = np.asarray(origin) + rng.uniform(-50, 50, (n_agents, 1, 2))
    speed = rng.uniform(0.5, 15, n_agents)
    heading = rng.uniform(-np.pi, np.pi, n_agents)
    vel = np.stack([np.cos(heading), np.sin(heading)], -1) * speed[:, None]
    xy = start + vel[:, None, :] * (DT * np.arange(t))[None, :, None]
    valid = np.ones((n_agents, t), bool)
    if with_gaps:
        for a in range(n_agents):
            if a == focal:
                continue
            kind = a % 3
            if kind == 0:
                valid[a, : rng.integers(1, t // 2)] = False  # appears late
            elif kind == 1:
                valid[a, rng.integers(t // 2, t) :] = False  # vanishes
            else:
                lo = rng.integers(1, t - 5)
                valid[a, lo : lo + 3] = False  # a hole
    xy[~valid] = np.nan
    if timestamps is None:
        timestamps = 315_969_629.0 + DT * np.arange(t)
    return Scene(
        source="synthetic",
        scene_id=scene_id,
        city="PIT",
        xy=xy,
        valid=valid,
        t_obs=t_obs,
        track_ids=np.array([f"track{a}" for a in range(n_agents)]),
        object_types=np.array(["AGENT" if a == focal else "OTHERS" for a in range(n_agents)]),
        categories=np.full(n_agents, NO_CATEGORY, np.int8),
        focal=focal,
        av=-1,
        timestamps=np.asarray(timestamps, np.float64),
        dt=DT,
    )


def assert_same_scene(a: Scene, b: Scene, *, same_order: bool = True) -> None:
    """Equal scenes; with `same_order` False, equal up to the order of the tracks."""
    for name in ("source", "scene_id", "city", "t_obs", "dt", "map_ref"):
        assert getattr(a, name) == getattr(b, name), name
    np.testing.assert_array_equal(a.timestamps, b.timestamps)
    assert a.timing == b.timing
    if same_order:
        perm = np.arange(b.n_agents)
    else:
        assert sorted(a.track_ids) == sorted(b.track_ids)
        perm = np.array([int(np.flatnonzero(b.track_ids == t)[0]) for t in a.track_ids])
    np.testing.assert_array_equal(a.track_ids, b.track_ids[perm])
    np.testing.assert_array_equal(a.object_types, b.object_types[perm])
    np.testing.assert_array_equal(a.categories, b.categories[perm])
    np.testing.assert_array_equal(a.valid, b.valid[perm])
    np.testing.assert_array_equal(a.xy, b.xy[perm])  # NaN == NaN here
    assert a.xy.dtype == b.xy.dtype == np.float64
    assert a.track_ids[a.focal] == b.track_ids[b.focal]
    assert (a.av == -1) == (b.av == -1)
    if a.av >= 0:
        assert a.track_ids[a.av] == b.track_ids[b.av]


def assert_same_scenes(a: list[Scene], b: list[Scene]) -> None:
    assert [s.scene_id for s in a] == [s.scene_id for s in b]
    for x, y in zip(a, b, strict=True):
        assert_same_scene(x, y)
