"""The synthetic road network: lanes, lane graph, intersections and the drivable raster."""

from __future__ import annotations

import numpy as np
import pytest

from mpbench.data.synthetic import world_map
from mpbench.data.synthetic.world import (
    CONNECTOR,
    LEFT,
    RIGHT,
    ROAD,
    STRAIGHT,
    WorldSettings,
    build_world,
)

SMALL = WorldSettings(grid=3)  #: a quick world for the tests that build their own


@pytest.fixture(scope="module")
def world():
    return build_world(0)


def test_same_seed_same_world_other_seed_other_world():
    a = build_world.__wrapped__(3, SMALL)
    b = build_world.__wrapped__(3, SMALL)
    c = build_world.__wrapped__(4, SMALL)
    np.testing.assert_array_equal(a.pts, b.pts)
    np.testing.assert_array_equal(a.map.raster, b.map.raster)
    np.testing.assert_array_equal(a.succ, b.succ)
    assert a.pts.shape != c.pts.shape or not np.array_equal(a.pts, c.pts)


def test_memoised(world):
    assert build_world(0) is world
    assert world_map(0) is world.map


def test_every_lane_goes_on_and_connects(world):
    for i in range(world.n_lanes):
        nxt = world.succ[i][world.succ[i] >= 0]
        assert len(nxt), f"lane {i} is a dead end"
        for j in nxt:
            assert np.hypot(*(world.lane(i)[-1] - world.lane(j)[0])) < 0.5
            # Roads lead into connectors through an intersection, connectors onto roads.
            assert world.kind[j] == (CONNECTOR if world.kind[i] == ROAD else ROAD)


def test_turn_tags_match_the_geometry(world):
    conn = np.flatnonzero(world.kind == CONNECTOR)
    assert set(world.turn[conn]) == {STRAIGHT, LEFT, RIGHT}
    for i in conn:
        h = np.unwrap(world.heading[world.off[i] : world.off[i] + world.n[i]])
        change = np.degrees(h[-1] - h[0])
        if world.turn[i] == LEFT:
            assert change > 40
        elif world.turn[i] == RIGHT:
            assert change < -40
        else:
            assert abs(change) < 45


def test_multi_lane_roads_in_both_directions_and_curves(world):
    roads = np.flatnonzero(world.kind == ROAD)
    mids = world.pts[world.off[roads] + world.n[roads] // 2]
    heads = world.heading[world.off[roads] + world.n[roads] // 2]
    d = np.hypot(*(mids[:, None] - mids[None]).transpose(2, 0, 1))
    dh = np.abs(np.angle(np.exp(1j * (heads[:, None] - heads[None]))))
    beside = (d > 2.5) & (d < 4.5)  # one lane width apart
    assert (beside & (dh < 0.2)).any(), "no road with two lanes in one direction"
    assert (beside & (dh > np.pi - 0.2)).any(), "no road with both directions"
    bends = [
        np.ptp(np.unwrap(world.heading[world.off[i] : world.off[i] + world.n[i]])) for i in roads
    ]
    assert max(bends) > np.radians(8), "no curved road"
    assert world.signal.any() and world.stop_sign.any()
    assert (world.limit > 0).all()


def test_raster_covers_the_lanes_and_not_the_blocks(world):
    m = world.map
    assert m.city == "SYN" and m.resolution == 1.0 and m.source == "synthetic:seed=0"
    assert m.contains(world.pts).all()
    assert m.contains(world.park_xy).all()
    assert not m.contains(world.walk_xy).any()  # pavements are beside the road
    assert 0.1 < m.drivable_share() < 0.4
    # Pixel centres sit on integer city points, as Argoverse 1 rasters' do.
    centre = m.pixel_centres(np.array([0]), np.array([0]))[0]
    np.testing.assert_allclose(centre, np.round(centre))
    assert len(m.centerlines) == world.n_lanes


def test_slots_and_speed_limits(world):
    assert len(world.slot_lane) > 200
    assert (world.slot_s >= 0).all() and (world.slot_s <= world.length[world.slot_lane]).all()
    conn = world.kind[np.repeat(np.arange(world.n_lanes), world.n)] == CONNECTOR
    assert world.vlim[conn].min() > 2.0  # the tightest turn is still drivable
    assert world.vlim.max() <= world.settings.v_max_ms
