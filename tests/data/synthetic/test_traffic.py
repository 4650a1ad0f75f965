"""The traffic simulation and whole scenes: determinism, agent counts, realism, multi-modality."""

from __future__ import annotations

import numpy as np
import pytest

from mpbench.core.scene import NO_CATEGORY
from mpbench.data.synthetic.scenes import make_scenes
from mpbench.data.synthetic.traffic import (
    DEFAULT_DRIVERS,
    Vehicles,
    draw_drivers,
    draw_routes,
    simulate,
)
from mpbench.data.synthetic.world import CONNECTOR, LEFT, RIGHT, ROAD, STRAIGHT, build_world

T = 50


@pytest.fixture(scope="module")
def world():
    return build_world(0)


@pytest.fixture(scope="module")
def scenes(world):
    return make_scenes(world, [(f"s{i}", (7, i), None) for i in range(48)])


def _vehicles(world, lanes, s, seed=0, steps=80):
    rng = np.random.default_rng(seed)
    n = len(lanes)
    drv = draw_drivers(rng, n, steps, DEFAULT_DRIVERS)
    route = draw_routes(world, np.asarray(lanes), rng.random((n, DEFAULT_DRIVERS.route_lanes - 1)))
    v = world.limit[lanes] * 0.8
    return Vehicles(scene=np.arange(n), route=route, s=np.asarray(s, float), v=v, **drv)


def _has_hole(valid: np.ndarray) -> bool:
    idx = np.flatnonzero(valid)
    return len(idx) > 0 and idx[-1] - idx[0] + 1 > len(idx)


def _heading_change_deg(xy: np.ndarray) -> np.ndarray:
    """(V,) degrees from the first to the last half second of tracks xy (V, T, 2)."""
    d0, d1 = xy[:, 5] - xy[:, 0], xy[:, -1] - xy[:, -6]
    a = np.arctan2(d1[:, 1], d1[:, 0]) - np.arctan2(d0[:, 1], d0[:, 0])
    return np.degrees(np.angle(np.exp(1j * a)))


def test_same_seed_same_scene(world, scenes):
    again = make_scenes(world, [(f"s{i}", (7, i), None) for i in (3, 4)])
    for a, b in zip(scenes[3:5], again, strict=True):
        np.testing.assert_array_equal(a.xy, b.xy)
        np.testing.assert_array_equal(a.valid, b.valid)
        np.testing.assert_array_equal(a.timestamps, b.timestamps)
    other = make_scenes(world, [("s3", (8, 3), None)])[0]
    assert other.n_agents != scenes[3].n_agents or not np.allclose(
        other.xy[1, 0], scenes[3].xy[1, 0]
    )


@pytest.mark.parametrize("n", [1, 2, 64, 512])
def test_agent_count_is_exact(world, n):
    (s,) = make_scenes(world, [(f"a{n}", (1, n), n)])
    assert s.n_agents == n and s.xy.shape == (n, T, 2) and s.valid.any(axis=1).all()
    assert s.object_types[s.focal] == "AGENT"
    assert list(s.object_types).count("AGENT") == 1
    if n == 1:
        assert s.av == -1
    else:
        assert s.av >= 0 and s.object_types[s.av] == "AV" and s.valid[s.av].all()
    assert len(set(s.track_ids)) == n


def test_scene_record(scenes):
    for s in scenes:
        assert s.source == "synthetic" and s.city == "SYN" and s.map_ref == "synthetic:seed=0"
        assert s.t_obs == 20 and s.t_fut == 30 and s.dt == 0.1
        assert (np.diff(s.timestamps) > 0).all() and s.timestamps[0] > 3e8
        assert (s.categories == NO_CATEGORY).all()
        assert s.valid[s.focal].all()
        assert np.isnan(s.xy[~s.valid]).all() and np.isfinite(s.xy[s.valid]).all()
        # Tracks in order of first appearance, as an Argoverse 1 CSV lists them.
        first = s.valid.argmax(axis=1)
        assert (np.diff(first[2:]) >= 0).all()
    agents = [s.n_agents for s in scenes]
    assert min(agents) >= 5 and max(agents) <= 183 and 15 < np.median(agents) < 60


def test_focal_moves_on_the_drivable_area(world, scenes):
    for s in scenes:
        xy, t = s.xy[s.focal], s.timestamps
        assert world.map.contains(xy).mean() > 0.95
        speed = np.hypot(*(xy[10:] - xy[:-10]).T) / (t[10:] - t[:-10])  # over ~1 s: noise-proof
        assert speed.mean() > 1.0 and speed.max() < 40


def test_tracks_have_gaps_come_and_go_and_some_are_parked(scenes):
    others = [(s, i) for s in scenes for i in range(2, s.n_agents)]
    valid = np.array([s.valid[i].mean() for s, i in others])
    assert 0.2 < valid.mean() < 0.7
    assert any(_has_hole(s.valid[i]) for s, i in others), "no track with dropped detections"
    assert any(s.timing.irregular for s in scenes)
    still = sum(
        s.valid[i].sum() >= 20 and np.ptp(s.xy[i][s.valid[i]], axis=0).max() < 1.0
        for s, i in others
    )
    assert still > 0, "no parked or stopped track"


def test_tracking_noise_is_centimetres(scenes):
    res = []
    for s in scenes:
        xy = s.xy[s.focal]
        res.append(np.hypot(*(xy[1:-1] - (xy[:-2] + xy[2:]) / 2).T))  # second differences
    med = np.median(np.concatenate(res))
    assert 0.01 < med < 0.2


def test_simulated_vehicles_stay_on_their_lanes_and_stop(world):
    lanes = np.flatnonzero(world.kind == ROAD)[::3]
    veh = _vehicles(world, lanes, np.maximum(world.length[lanes] - 40.0, 0.0))
    dts = np.full((len(lanes), 80), 0.1)
    xy, v = simulate(world, veh, dts, np.zeros((len(lanes), len(world.node_xy))), 0)
    assert xy.shape == (len(lanes), 81, 2) and v.shape == (len(lanes), 81)
    assert world.map.contains(xy).mean() > 0.97
    assert v.max() < 40 and v.min() >= 0
    assert (v.min(axis=1) < 0.5).any(), "nobody stopped at a red signal or a stop sign"


def test_futures_are_multi_modal(world):
    """From one approach lane, vehicles that differ only in their route choice go left,
    straight and right, and their paths say so."""
    approach = [
        i
        for i in world.approach_lanes()
        if world.group[i] >= 0  # a signal, green all along below (a stop sign would stop them)
        and {world.turn[j] for j in world.succ[i] if j >= 0} == {STRAIGHT, LEFT, RIGHT}
    ]
    lane = approach[0]
    n = 45
    lanes = np.full(n, lane)
    s = np.full(n, max(world.length[lane] - 25.0, 0.0))
    veh = _vehicles(world, lanes, s, seed=5, steps=90)
    dts = np.full((n, 90), 0.1)
    green = np.zeros((n, len(world.node_xy)))  # signal clocks: the approach has green
    node = world.end_node[lane]
    green[:, node] = 0.5 * world.cycle_s[node] if world.group[lane] == 1 else 0.0
    xy, _ = simulate(world, veh, dts, green, 0)
    tags = world.turn[veh.route[:, 1]]
    change = _heading_change_deg(xy)
    moved = np.hypot(*(xy[:, -1] - xy[:, 0]).T) > 20
    assert set(tags[moved]) == {STRAIGHT, LEFT, RIGHT}
    assert (change[moved & (tags == LEFT)] > 45).all()
    assert (change[moved & (tags == RIGHT)] < -45).all()
    assert (np.abs(change[moved & (tags == STRAIGHT)]) < 30).all()
    assert world.kind[veh.route[0, 1]] == CONNECTOR
