"""Map-based goal points: the forgetting-factor smoothing, the circle, the cone, the fallbacks, the
agent frame and the task's horizon and window, on tracks and drivable maps built in code."""

from __future__ import annotations

import numpy as np
import pytest

from mpbench.core.scene import NO_CATEGORY, Scene
from mpbench.core.task import AV1, AV2
from mpbench.maps.raster import DrivableMap
from mpbench.models.goals import (
    GoalSettings,
    goal_points,
    goal_points_batch,
    goal_result,
    goal_results,
    smoothed_heading_speed,
)
from tests.models.helpers import cut

DT = 0.1
ORIGIN = np.array([4123.25, 1987.75])  # Argoverse-like city coordinates


def track(heading_deg: float, speed: float, t: int = 50, at: int = 19) -> np.ndarray:
    """(t, 2) a straight track at `speed` m/s along `heading_deg`, at ORIGIN at step `at`."""
    h = np.deg2rad(heading_deg)
    steps = (np.arange(t) - at) * DT * speed
    return ORIGIN + steps[:, None] * np.array([np.cos(h), np.sin(h)])


def scene_of(
    focal_xy: np.ndarray, scene_id: str = "s", valid: np.ndarray | None = None, t_obs: int = 20
) -> Scene:
    """A scene of the focal track (T, 2) and one parked car, `t_obs` observed steps."""
    t = len(focal_xy)
    parked = np.tile(ORIGIN + np.array([30.0, 30.0]), (t, 1))
    xy = np.stack([focal_xy, parked])
    v = np.ones((2, t), bool) if valid is None else np.stack([valid, np.ones(t, bool)])
    xy[~v] = np.nan
    return Scene(
        source="synthetic",
        scene_id=scene_id,
        city="PIT",
        xy=xy,
        valid=v,
        t_obs=t_obs,
        track_ids=np.array(["focal", "parked"]),
        object_types=np.array(["AGENT", "OTHERS"]),
        categories=np.full(2, NO_CATEGORY, np.int8),
        focal=0,
        av=-1,
        timestamps=100.0 + DT * np.arange(t),
        dt=DT,
    )


def road_map(*boxes: tuple[float, float, float, float], resolution: float = 0.5) -> DrivableMap:
    """A map around ORIGIN, drivable in the boxes (xmin, ymin, xmax, ymax) relative to ORIGIN."""
    x0, y0 = ORIGIN
    m = DrivableMap.empty("PIT", (x0 - 80, y0 - 80, x0 + 80, y0 + 80), resolution)
    raster = m.raster.copy()
    for xmin, ymin, xmax, ymax in boxes:
        u0, v0 = np.floor(m.to_pixel(ORIGIN + np.array([xmin, ymin]))).astype(int)
        u1, v1 = np.ceil(m.to_pixel(ORIGIN + np.array([xmax, ymax]))).astype(int)
        raster[v0:v1, u0:u1] = True
    return DrivableMap(city="PIT", raster=raster, city_to_pixel=m.city_to_pixel)


EAST_ROAD = (-80.0, -4.0, 80.0, 4.0)  # an 8 m road along +x through the agent
CROSS_ROAD = (-4.0, -80.0, 4.0, 80.0)


# --- forgetting-factor smoothing -------------------------------------------------------------


def test_constant_heading_and_speed():
    xy = track(30.0, 12.0)[:20]
    h, v = smoothed_heading_speed(xy, np.ones(20, bool), DT * np.arange(20))
    assert h == pytest.approx(np.deg2rad(30.0), abs=1e-9)
    assert v == pytest.approx(12.0, rel=1e-9)


def test_turn_recent_steps_dominate():
    """15 displacements east then 4 north: the weighted mean of unit vectors, λ^(T-t)."""
    d = np.array([[1.0, 0.0]] * 15 + [[0.0, 1.0]] * 4)
    xy = np.concatenate([[[0.0, 0.0]], np.cumsum(d, axis=0)])
    for lam in (0.5, 0.8):
        w = lam ** np.arange(18, -1, -1)  # displacement i ends at step i + 1; T = 19
        expected = np.arctan2((w * d[:, 1]).sum(), (w * d[:, 0]).sum())
        h, v = smoothed_heading_speed(xy, np.ones(20, bool), DT * np.arange(20), forgetting=lam)
        assert h == pytest.approx(expected, abs=1e-9)
        assert h > np.deg2rad(45.0)  # 4 recent steps north outweigh 15 older ones east
        assert v == pytest.approx(10.0)
    h_fast, _ = smoothed_heading_speed(xy, np.ones(20, bool), DT * np.arange(20), forgetting=0.3)
    assert h_fast > h  # a smaller λ forgets faster


def test_heading_wraps_around_pi():
    """Driving west with steps alternating +179° and -179°: the raw angles average ~0, the unit
    vectors average to ±180°."""
    d = np.array([[np.cos(a), np.sin(a)] for a in np.deg2rad([179.0, -179.0] * 10)[:19]])
    xy = np.concatenate([[[0.0, 0.0]], np.cumsum(d, axis=0)])
    h, v = smoothed_heading_speed(xy, np.ones(20, bool), DT * np.arange(20))
    assert abs(abs(h) - np.pi) < np.deg2rad(1.0)
    assert v == pytest.approx(10.0)


@pytest.mark.parametrize("lam", [0.0, 1.0, -0.5, 1.5])
def test_forgetting_outside_unit_interval_raises(lam):
    xy = track(0.0, 5.0)[:20]
    with pytest.raises(ValueError, match="forgetting"):
        smoothed_heading_speed(xy, np.ones(20, bool), DT * np.arange(20), forgetting=lam)
    with pytest.raises(ValueError, match="forgetting"):
        GoalSettings(forgetting=lam)


def test_speed_from_timestamps_with_a_gap():
    """10 m/s; a 0.6 s hole in the timestamps and two missing (invalid) steps: still 10 m/s."""
    ts = DT * np.arange(20)
    ts[12:] += 0.5  # the recorder skipped 0.5 s
    xy = np.stack([10.0 * ts, np.zeros(20)], axis=-1)
    valid = np.ones(20, bool)
    valid[[15, 16]] = False
    xy[~valid] = np.nan
    h, v = smoothed_heading_speed(xy, valid, ts)
    assert v == pytest.approx(10.0, rel=1e-9)
    assert h == pytest.approx(0.0, abs=1e-12)
    # assuming the nominal 0.1 s steps would have read the gap as a jump
    assert np.max(np.hypot(*np.diff(xy[valid], axis=0).T)) / DT > 40


def test_standing_still_has_no_heading():
    xy = np.tile([5.0, 5.0], (20, 1)) + 0.001 * np.random.default_rng(0).normal(size=(20, 2))
    h, v = smoothed_heading_speed(xy, np.ones(20, bool), DT * np.arange(20))
    assert np.isnan(h) and v < 0.1


# --- goal points on a map --------------------------------------------------------------------


def _angles(points: np.ndarray, heading: float) -> np.ndarray:
    return np.abs(np.angle(np.exp(1j * (np.arctan2(points[:, 1], points[:, 0]) - heading))))


def test_goals_inside_drivable_circle_and_cone():
    sc = scene_of(track(0.0, 9.0))
    dmap = road_map(EAST_ROAD, CROSS_ROAD)
    s = GoalSettings(accel_mps2=0.0)  # the paper's radius H * v
    res = goal_result(sc, dmap, s)
    assert res.points.shape == (32, 2) and res.points.dtype == np.float32
    assert res.fallback == ""
    assert res.radius == pytest.approx(27.0)  # H * v = 3 s * 9 m/s
    city = sc.frame().to_city(res.points.astype(np.float64))
    assert dmap.contains(city).all()
    assert (np.hypot(*res.points.T) <= res.radius + 1e-4).all()
    assert (_angles(res.points, res.heading) <= np.deg2rad(s.cone_deg) + 1e-6).all()
    assert len(np.unique(res.points, axis=0)) == 32  # distinct cells


def test_rotated_raster():
    """A raster whose pixel axes are turned 30° from the city axes (as Argoverse 1 map rasters
    may be): the goals are still drivable cells inside the circle."""
    base = road_map(EAST_ROAD, CROSS_ROAD)
    c, s = np.cos(np.deg2rad(30.0)), np.sin(np.deg2rad(30.0))
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    about = np.array([[1.0, 0.0, -ORIGIN[0]], [0.0, 1.0, -ORIGIN[1]], [0.0, 0.0, 1.0]])
    back = np.linalg.inv(about)
    dmap = DrivableMap("PIT", base.raster, base.city_to_pixel @ back @ turn @ about)
    sc = scene_of(track(-30.0, 9.0))  # along the turned east road
    res = goal_result(sc, dmap)
    assert res.fallback == ""
    assert dmap.contains(sc.frame().to_city(res.points.astype(np.float64))).all()
    assert (np.hypot(*res.points.T) <= res.radius + 1e-4).all()


@pytest.mark.parametrize("n", [1, 7, 32, 100])
def test_exactly_n_goals(n):
    sc = scene_of(track(0.0, 9.0))
    pts = goal_points(sc, road_map(EAST_ROAD), GoalSettings(n_goals=n))
    assert pts.shape == (n, 2)


def test_deterministic_per_scene():
    a = scene_of(track(0.0, 9.0), "a")
    b = scene_of(track(10.0, 7.0), "b")
    dmap = road_map(EAST_ROAD, CROSS_ROAD)
    alone = goal_points(a, dmap)
    np.testing.assert_array_equal(alone, goal_points(a, dmap))
    batch = goal_points_batch([b, a], [dmap, dmap])
    np.testing.assert_array_equal(batch[1], alone)  # the same in any batch
    other = goal_points(scene_of(track(0.0, 9.0), "c"), dmap)
    assert not np.array_equal(other, alone)  # another id, another draw
    seeded = goal_points(a, dmap, GoalSettings(seed=1))
    assert not np.array_equal(seeded, alone)


def test_batch_with_a_provider_and_no_maps():
    scenes = [scene_of(track(0.0, 9.0), "a"), scene_of(track(0.0, 9.0), "b")]
    dmap = road_map(EAST_ROAD)

    class Provider:
        def lookup(self, scene):
            return type("Hit", (), {"map": dmap if scene.scene_id == "a" else None})()

    out = goal_points_batch(scenes, Provider())
    assert out.shape == (2, 32, 2) and out.dtype == np.float32
    np.testing.assert_array_equal(out[0], goal_points(scenes[0], dmap))
    np.testing.assert_array_equal(out[1], goal_points(scenes[1], None))
    assert goal_points_batch([], None).shape == (0, 32, 2)
    assert [r.fallback for r in goal_results(scenes, None)] == ["no_map", "no_map"]


# --- fallbacks -------------------------------------------------------------------------------


def test_tiny_drivable_area_falls_back_to_constant_velocity():
    sc = scene_of(track(0.0, 9.0))
    dmap = road_map((5.0, -0.5, 7.0, 0.5))  # 4 x 2 cells of 0.5 m ahead
    res = goal_result(sc, dmap)
    assert res.fallback == "cv" and res.points.shape == (32, 2)
    first = sc.frame().to_city(res.points[:8].astype(np.float64))
    assert dmap.contains(first).all()  # the drivable cells come first
    assert np.allclose(res.points[8:, 1], 0.0, atol=1e-4)  # then the line along the heading
    assert (np.diff(res.points[8:, 0]) > 0).all()


def test_cells_off_the_cone_are_a_wider_cone_then_the_circle():
    sc = scene_of(track(0.0, 9.0))
    side = road_map((-4.0, 5.0, 4.0, 80.0))  # a road only to the left, 50-90° off the heading
    assert goal_result(sc, side).fallback in ("wide_cone", "circle")
    behind = road_map((-80.0, -4.0, -3.0, 4.0))  # only behind the agent
    res = goal_result(sc, behind)
    assert res.fallback == "circle"
    assert (res.points[:, 0] < 0).all()


def test_no_map_constant_velocity_line():
    sc = scene_of(track(0.0, 10.0))
    res = goal_result(sc, None, GoalSettings(accel_mps2=0.0))
    assert res.fallback == "no_map" and res.points.shape == (32, 2)
    np.testing.assert_allclose(res.points[:, 1], 0.0, atol=1e-4)
    expected = 1.5 * 30.0 * np.arange(1, 33) / 32  # up to 1.5 x the radius H * v = 30 m
    np.testing.assert_allclose(res.points[:, 0], expected, rtol=1e-5)


def test_stopped_agent_gets_the_minimum_radius():
    sc = scene_of(np.tile(ORIGIN, (50, 1)))
    s = GoalSettings()
    res = goal_result(sc, road_map(EAST_ROAD), s)
    assert res.speed == 0.0
    assert res.radius == s.min_radius_m
    assert res.points.shape == (32, 2) and res.fallback == ""
    assert (np.hypot(*res.points.T) <= s.min_radius_m + 1e-4).all()
    slow = goal_result(scene_of(track(0.0, 1.0)), road_map(EAST_ROAD), s)
    assert slow.radius == s.min_radius_m  # H * v = 3 m is below the minimum


def test_accel_widens_the_circle():
    sc = scene_of(track(0.0, 10.0))
    res = goal_result(sc, road_map(EAST_ROAD), GoalSettings(accel_mps2=2.0))
    assert res.radius == pytest.approx(30.0 + 9.0)
    assert np.hypot(*res.points.T).max() > 30.0


# --- the agent frame -------------------------------------------------------------------------


def test_goal_ahead_of_an_agent_heading_north():
    """Heading north in the city frame, one narrow road straight north: in the agent frame the
    goals lie straight ahead, x > 0 and y = 0 (to within a cell)."""
    sc = scene_of(track(90.0, 8.0))
    assert sc.frame().heading == pytest.approx(np.pi / 2)
    dmap = road_map((-0.25, 0.5, 0.25, 80.0), resolution=0.5)  # one cell wide, north of it
    pts = goal_points(sc, dmap, GoalSettings(n_goals=8))
    assert (pts[:, 0] > 0).all()
    np.testing.assert_allclose(pts[:, 1], 0.0, atol=0.3)
    city = sc.frame().to_city(pts.astype(np.float64))
    assert (city[:, 1] > ORIGIN[1]).all()  # north in the city frame


def test_heading_from_smoothing_not_the_last_step():
    """A last step that jitters sideways turns the frame, not the cone: the goals stay on the
    road ahead of the smoothed heading."""
    xy = track(0.0, 8.0)
    xy[19] = xy[18] + [0.0, 0.15]  # the last observed step points north
    sc = scene_of(xy)
    assert sc.frame().heading == pytest.approx(np.pi / 2)
    res = goal_result(sc, road_map(EAST_ROAD, CROSS_ROAD))
    assert res.heading == pytest.approx(-np.pi / 2, abs=0.35)  # east, seen from that frame
    city = sc.frame().to_city(res.points.astype(np.float64))
    assert np.median(city[:, 0] - ORIGIN[0]) > 5  # mostly east of the agent


def test_default_radius_adds_the_acceleration_term():
    """The default widens the paper's H * v by a * H² / 2 (a = 2 m/s²): 30 + 9 = 39 m at 10 m/s."""
    res = goal_result(scene_of(track(0.0, 10.0)), None)
    assert res.radius == pytest.approx(3.0 * 10.0 + 0.5 * 2.0 * 3.0**2)


# --- the task --------------------------------------------------------------------------------


def test_the_settings_follow_the_task():
    assert GoalSettings() == GoalSettings().for_task(AV1)
    s = GoalSettings(n_goals=8).for_task(AV2)
    assert (s.horizon_s, s.t_obs, s.n_goals) == (6.0, 50, 8)
    assert GoalSettings().max_radius_m == 100.0  # the cap is a speed: 100 m at 3 s
    assert s.max_radius_m == pytest.approx(200.0)


def test_argoverse_2s_horizon_reaches_twice_as_far():
    """At 10 m/s for 6 s: the circle's radius H * v = 60 m (96 m with the default a * H² / 2),
    the no-map line up to 1.5 times it."""
    sc = scene_of(track(0.0, 10.0, t=110, at=49), t_obs=50)
    res = goal_result(sc, None, GoalSettings(accel_mps2=0.0).for_task(AV2))
    assert res.radius == pytest.approx(60.0)
    np.testing.assert_allclose(res.points[:, 0], 1.5 * 60.0 * np.arange(1, 33) / 32, rtol=1e-5)
    assert goal_result(sc, None, GoalSettings().for_task(AV2)).radius == pytest.approx(96.0)
    on_road = goal_result(sc, road_map(EAST_ROAD), GoalSettings().for_task(AV2))
    assert np.hypot(*on_road.points.T).max() > 60.0


def test_only_the_tasks_observed_window_is_read():
    """What the focal agent did before the task's last t_obs observed steps changes nothing."""
    xy = track(0.0, 10.0, t=110, at=49)
    xy[:30] = xy[30] + DT * (np.arange(30) - 30)[:, None] * [0.0, 3.0]  # north at 3 m/s first
    sc = scene_of(xy, "turned", t_obs=50)
    dmap = road_map(EAST_ROAD, CROSS_ROAD)
    s1 = GoalSettings().for_task(AV1)
    a = goal_result(sc, dmap, s1)
    b = goal_result(cut(sc, 20, 30), dmap, s1)
    np.testing.assert_array_equal(a.points, b.points)
    assert (a.heading, a.speed) == (b.heading, b.speed)
    c = goal_result(sc, dmap, GoalSettings().for_task(AV2))  # 5 s: the slow start is seen
    assert c.speed < a.speed
