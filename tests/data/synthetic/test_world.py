"""The synthetic road network: lanes, lane graph, intersections and the drivable raster."""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np
import pytest

from mpbench.data.synthetic import world_map
from mpbench.data.synthetic.world import (
    CONNECTOR,
    DEFAULT_WORLD,
    LEFT,
    RIGHT,
    ROAD,
    STRAIGHT,
    World,
    WorldSettings,
    build_world,
)

SMALL = WorldSettings(grid=3)  #: a quick world for the tests that build their own
#: repr(DEFAULT_WORLD) before issue 31 moved literals of `build_world` into WorldSettings: the
#: repr keys cached synthetic scenes and names their content (`source._parts`).
DEFAULT_REPR = (
    "WorldSettings(grid=6, spacing_m=(100.0, 170.0), jitter_m=8.0, bow_share=0.25, "
    "bow_m=(3.0, 10.0), arterial_share=0.4, arterial_lanes=(0.0, 0.6, 0.4), "
    "local_lanes=(0.65, 0.35, 0.0), arterial_limit_ms=(15.0, 20.0), "
    "local_limit_ms=(10.0, 13.0), lane_width_m=3.5, parking_share=0.6, parking_width_m=2.4, "
    "parking_spacing_m=6.5, sidewalk_m=2.5, trim_extra_m=6.0, sample_m=1.0, slot_m=30.0, "
    "a_lat_ms2=3.0, v_max_ms=30.0, turn_weights=(0.75, 0.125, 0.125), signal_share=0.7, "
    "resolution_m=1.0, margin_m=30.0)"
)
#: sha256 of world 0 (`lanes_digest`), the same before and after issue 31 split `build_world`
#: into steps (commit 13dd5a3 and after).
WORLD0_DIGEST = "e4bc8207aa3c5d13fcbe65682324778141ce0c29d49311e8776d90aadac31eae"


def lanes_digest(w: World) -> str:
    """A digest of every array of a world but its raster (whose edge pixels rest on a BLAS
    product, which may round otherwise on another CPU): lanes, graph, controls, slots, parking
    and pedestrian paths."""
    h = hashlib.sha256()
    for f in dataclasses.fields(World):
        if f.name in ("seed", "settings", "map"):
            continue
        v = getattr(w, f.name)
        for a in v if isinstance(v, tuple) else (v,):
            h.update(f"{f.name} {a.dtype.str} {a.shape}".encode())
            h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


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


def test_world_0_is_what_it_was(world):
    assert lanes_digest(world) == WORLD0_DIGEST


def test_settings_repr_keys_what_it_keyed():
    assert repr(DEFAULT_WORLD) == DEFAULT_REPR
    # A setting that was a literal shows once it differs from the literal, so it is keyed.
    changed = dataclasses.replace(DEFAULT_WORLD, walk_spacing_m=5.0)
    assert repr(changed) == DEFAULT_REPR[:-1] + ", walk_spacing_m=5.0)"


def test_settings_that_were_literals_take_effect():
    w = build_world.__wrapped__(3, dataclasses.replace(SMALL, walk_spacing_m=5.0, cycle_s=(60, 61)))
    steps = np.hypot(*np.diff(w.walk_xy, axis=0).T)
    assert 4.5 < np.median(steps) <= 5.0
    assert (w.cycle_s >= 60).all() and (w.cycle_s <= 61).all()
