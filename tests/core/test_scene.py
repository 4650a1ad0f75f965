"""Scene, Timing, AgentFrame and SceneBatch, on small scenes built in code."""

from __future__ import annotations

import numpy as np
import pytest

from mpbench.core.scene import (
    HEADING_MIN_DISPLACEMENT_M,
    AgentFrame,
    SceneBatch,
    Timing,
)
from tests.scenes import CITY_ORIGINS, DT, T_FUT, T_OBS, make_scene

# ---------------------------------------------------------------- AgentFrame


@pytest.mark.parametrize("origin", CITY_ORIGINS)
@pytest.mark.parametrize("seed", range(4))
def test_frame_round_trip_is_exact(origin, seed):
    rng = np.random.default_rng(seed)
    frame = AgentFrame(origin=np.asarray(origin, np.float64), heading=rng.uniform(-np.pi, np.pi))
    pts = np.asarray(origin) + rng.uniform(-200, 200, (64, 2))
    local = frame.to_local(pts)
    assert local.dtype == np.float64 and local.shape == pts.shape
    np.testing.assert_allclose(frame.to_city(local), pts, rtol=0, atol=1e-9)
    # And the other way round, on local points.
    loc = rng.uniform(-100, 100, (5, 7, 2))
    np.testing.assert_allclose(frame.to_local(frame.to_city(loc)), loc, rtol=0, atol=1e-9)
    # A rigid transform keeps distances.
    d_city = np.linalg.norm(pts[1:] - pts[:-1], axis=-1)
    d_local = np.linalg.norm(local[1:] - local[:-1], axis=-1)
    np.testing.assert_allclose(d_local, d_city, rtol=0, atol=1e-9)


@pytest.mark.parametrize("origin", CITY_ORIGINS)
@pytest.mark.parametrize("heading", [0.0, 0.7, np.pi / 2, 2.5, -np.pi / 2, -3.0, np.pi])
def test_frame_of_track_centres_and_aligns(origin, heading):
    direction = np.array([np.cos(heading), np.sin(heading)])
    xy = np.asarray(origin) + np.arange(-19, 1)[:, None] * 1.3 * direction  # ends at origin
    frame = AgentFrame.of_track(xy, np.ones(len(xy), bool))
    np.testing.assert_array_equal(frame.origin, xy[-1])
    assert frame.origin.dtype == np.float64
    local = frame.to_local(xy)
    np.testing.assert_allclose(local[-1], [0.0, 0.0], atol=1e-12)
    last_step = local[-1] - local[-2]
    assert last_step[0] > 1.0 and abs(last_step[1]) < 1e-9  # along +x
    np.testing.assert_allclose(local[:, 1], 0.0, atol=1e-9)  # the whole straight track
    assert np.all(np.diff(local[:, 0]) > 0)
    assert np.isclose(np.cos(frame.heading - heading), 1.0)


def test_scene_frame_is_focal_frame_at_last_observed_step():
    scene = make_scene(5, focal=3, origin=CITY_ORIGINS[1], seed=7)
    frame = scene.frame()
    np.testing.assert_array_equal(frame.origin, scene.xy[3, T_OBS - 1])
    local = frame.to_local(scene.xy[3])
    np.testing.assert_allclose(local[T_OBS - 1], 0.0, atol=1e-12)
    step = local[T_OBS - 1] - local[T_OBS - 2]
    assert step[0] > 0 and abs(step[1]) < 1e-9


@pytest.mark.parametrize("jitter", [0.0, 0.3 * HEADING_MIN_DISPLACEMENT_M])
def test_stationary_track_has_heading_zero(jitter):
    rng = np.random.default_rng(1)
    xy = np.array(CITY_ORIGINS[0]) + rng.uniform(-jitter / 2, jitter / 2, (20, 2))
    frame = AgentFrame.of_track(xy, np.ones(20, bool))
    assert frame.heading == 0.0
    np.testing.assert_array_equal(frame.origin, xy[-1])
    # A single valid point, too.
    one = AgentFrame.of_track(xy[:1], np.ones(1, bool))
    assert one.heading == 0.0


def test_heading_uses_latest_point_far_enough():
    o = np.array(CITY_ORIGINS[0])
    xy = o + np.array(
        [
            [0.0, -5.0],  # heading from here: +pi/2
            [-1.0, -1.0],  # the latest one >= 0.1 m away: heading +pi/4
            [0.06, 0.0],  # 0.06 m away: too close
            [0.0, 0.05],  # 0.05 m away: too close
            [0.0, 0.0],  # the origin
        ]
    )
    frame = AgentFrame.of_track(xy, np.ones(5, bool))
    assert frame.heading == pytest.approx(np.pi / 4, abs=1e-9)
    np.testing.assert_array_equal(frame.origin, xy[-1])


def test_heading_threshold_is_inclusive():
    xy = np.array([[0.0, -3.0], [-HEADING_MIN_DISPLACEMENT_M, 0.0], [0.0, 0.0]])
    frame = AgentFrame.of_track(xy, np.ones(3, bool))
    assert frame.heading == pytest.approx(0.0, abs=1e-12)


def test_frame_uses_valid_points_only():
    o = np.array(CITY_ORIGINS[2])
    xy = o + np.array(
        [
            [-2.0, 0.0],  # valid: heading 0 to the origin
            [np.nan, np.nan],  # invalid
            [5.0, 300.0],  # invalid garbage: would give another heading
            [0.0, 0.0],  # valid: the last valid point
            [100.0, -100.0],  # invalid, after the last valid point: not the origin
            [np.nan, np.nan],
        ]
    )
    valid = np.array([True, False, False, True, False, False])
    frame = AgentFrame.of_track(xy, valid)
    np.testing.assert_array_equal(frame.origin, o)
    assert frame.heading == pytest.approx(0.0, abs=1e-12)
    assert np.isfinite(frame.heading)


def test_frame_of_track_without_valid_point_raises():
    with pytest.raises(ValueError, match="no valid point"):
        AgentFrame.of_track(np.zeros((5, 2)), np.zeros(5, bool))
    with pytest.raises(ValueError):
        AgentFrame.of_track(np.zeros((0, 2)), np.zeros(0, bool))


# ---------------------------------------------------------------- Scene


def test_scene_slices():
    scene = make_scene(4, seed=3)
    assert scene.n_agents == 4 and scene.t_obs == T_OBS and scene.t_fut == T_FUT
    assert scene.has_future
    assert scene.xy_obs.shape == (4, T_OBS, 2) and scene.xy_fut.shape == (4, T_FUT, 2)
    assert scene.valid_obs.shape == (4, T_OBS) and scene.valid_fut.shape == (4, T_FUT)
    np.testing.assert_array_equal(scene.xy_obs, scene.xy[:, :T_OBS])
    np.testing.assert_array_equal(scene.xy_fut, scene.xy[:, T_OBS:])
    np.testing.assert_array_equal(scene.valid_obs, scene.valid[:, :T_OBS])
    np.testing.assert_array_equal(scene.valid_fut, scene.valid[:, T_OBS:])
    np.testing.assert_array_equal(np.concatenate([scene.xy_obs, scene.xy_fut], axis=1), scene.xy)
    assert "synthetic:s" in repr(scene) and f"{T_OBS}+{T_FUT}" in repr(scene)


def test_scene_without_future():
    scene = make_scene(3, t_obs=T_OBS, t_fut=0)
    assert scene.t_fut == 0 and not scene.has_future
    assert scene.xy_fut.shape == (3, 0, 2) and scene.valid_fut.shape == (3, 0)
    np.testing.assert_array_equal(scene.xy_obs, scene.xy)


def test_scene_keeps_float64_coordinates_exactly():
    values = np.array([[4123.4567891, 1987.6543219], [4123.4567892, 4799.9999999]])
    scene = make_scene(2, t_obs=2, t_fut=0, with_gaps=False)
    scene.xy[0] = values
    assert scene.xy.dtype == np.float64
    assert scene.xy[0, 0, 0] == 4123.4567891 and scene.xy[0, 1, 1] == 4799.9999999
    np.testing.assert_array_equal(scene.xy_obs[0], values)
    # float32 could not have kept them: the test would be vacuous otherwise.
    assert not np.array_equal(values.astype(np.float32).astype(np.float64), values)


def test_scene_frame_origin_keeps_float64():
    scene = make_scene(2, t_obs=2, t_fut=0, with_gaps=False)
    scene.xy[0] = [[4123.4567891, 1987.6543219], [4124.4567891, 1987.6543219]]
    frame = scene.frame()
    assert frame.origin.dtype == np.float64
    assert tuple(frame.origin) == (4124.4567891, 1987.6543219)
    assert frame.heading == pytest.approx(0.0, abs=1e-9)


# ---------------------------------------------------------------- Timing


BASE_T = 315_969_629.0195


def test_timing_regular():
    ts = BASE_T + DT * np.arange(50)
    timing = Timing.of(ts, DT)
    assert not timing.irregular
    assert timing.span == pytest.approx(4.9, abs=1e-6)
    assert timing.max_gap == pytest.approx(0.1, abs=1e-6)
    assert timing.min_gap == pytest.approx(0.1, abs=1e-6)
    assert timing.dt == DT
    assert not make_scene(2, timestamps=ts).timing.irregular


def test_timing_one_gap_is_irregular():
    steps = np.full(49, DT)
    steps[25] = 0.2
    ts = BASE_T + np.concatenate([[0.0], np.cumsum(steps)])
    timing = Timing.of(ts, DT)
    assert timing.irregular
    assert timing.max_gap == pytest.approx(0.2, abs=1e-6)
    assert timing.min_gap == pytest.approx(0.1, abs=1e-6)
    assert timing.span == pytest.approx(5.0, abs=1e-6)
    scene = make_scene(2, timestamps=ts)
    assert scene.timing.irregular and scene.timing.max_gap == pytest.approx(0.2, abs=1e-6)


def test_timing_short_step_is_irregular():
    steps = np.full(49, DT)
    steps[10] = 0.04
    ts = BASE_T + np.concatenate([[0.0], np.cumsum(steps)])
    timing = Timing.of(ts, DT)
    assert timing.irregular
    assert timing.min_gap == pytest.approx(0.04, abs=1e-6)
    assert timing.max_gap == pytest.approx(0.1, abs=1e-6)
    assert timing.span == pytest.approx(4.84, abs=1e-6)


def test_timing_within_tolerance_is_regular():
    # Real Argoverse 1 steps wander by ~0.01-0.03 s around 0.1 s: not irregular.
    rng = np.random.default_rng(0)
    ts = BASE_T + np.concatenate([[0.0], np.cumsum(rng.uniform(0.085, 0.135, 49))])
    assert not Timing.of(ts, DT).irregular


def test_timing_of_one_timestamp():
    timing = Timing.of(np.array([BASE_T]), DT)
    assert timing.span == 0.0 and not timing.irregular


# ---------------------------------------------------------------- SceneBatch


@pytest.fixture
def two_scenes():
    return [
        make_scene(3, focal=1, origin=CITY_ORIGINS[0], seed=11, scene_id="a"),
        make_scene(7, focal=5, origin=CITY_ORIGINS[1], seed=12, scene_id="b"),
    ]


def test_batch_shapes_and_padding(two_scenes):
    batch = SceneBatch.of(two_scenes)
    t = T_OBS + T_FUT
    assert batch.xy.shape == (2, 7, t, 2) and batch.xy.dtype == np.float32
    assert batch.valid.shape == (2, 7, t) and batch.valid.dtype == bool
    assert batch.agent_mask.shape == (2, 7)
    np.testing.assert_array_equal(batch.agent_mask[0], [True] * 3 + [False] * 4)
    assert batch.agent_mask[1].all()
    # Padding: zero and never valid.
    assert not batch.valid[0, 3:].any()
    assert (batch.xy[0, 3:] == 0).all()
    # Real agents keep their masks; their invalid entries are zero, not NaN.
    for i, s in enumerate(two_scenes):
        np.testing.assert_array_equal(batch.valid[i, : s.n_agents], s.valid)
        assert (~s.valid).any()  # the scenes do have gaps
        assert (batch.xy[i, : s.n_agents][~s.valid] == 0).all()
    assert np.isfinite(batch.xy).all()
    np.testing.assert_array_equal(batch.focal, [1, 5])
    assert batch.focal.dtype == np.int64
    assert batch.t_obs == T_OBS and batch.scene_ids == ("a", "b")
    assert batch.origin.shape == (2, 2) and batch.origin.dtype == np.float64
    assert batch.heading.shape == (2,) and batch.heading.dtype == np.float64


def test_batch_is_in_each_focal_frame(two_scenes):
    batch = SceneBatch.of(two_scenes)
    for i, s in enumerate(two_scenes):
        f = s.frame()
        np.testing.assert_array_equal(batch.origin[i], f.origin)
        assert batch.heading[i] == f.heading
        assert batch.frame(i).heading == f.heading
        last = batch.xy[i, s.focal, T_OBS - 1]
        np.testing.assert_allclose(last, 0.0, atol=1e-6)
        step = batch.xy[i, s.focal, T_OBS - 1] - batch.xy[i, s.focal, T_OBS - 2]
        assert step[0] > 0 and abs(step[1]) < 1e-4  # heading along +x
        # Local values are small (tens of metres), unlike the ~4,000 m city ones.
        assert np.abs(batch.xy[i]).max() < 500


def test_batch_to_city_recovers_city_coordinates(two_scenes):
    batch = SceneBatch.of(two_scenes)
    for i, s in enumerate(two_scenes):
        frame = batch.frame(i)
        local = batch.xy[i, : s.n_agents]
        city = frame.to_city(local)
        # float32 of local values of up to a few hundred metres: well under a millimetre.
        np.testing.assert_allclose(city[s.valid], s.xy[s.valid], rtol=0, atol=1e-3)
        a, t = s.focal, T_OBS + 3
        np.testing.assert_allclose(frame.to_city(batch.xy[i, a, t]), s.xy[a, t], rtol=0, atol=1e-3)


def test_batch_of_one_scene():
    s = make_scene(4, seed=5)
    batch = SceneBatch.of([s])
    assert batch.xy.shape == (1, 4, T_OBS + T_FUT, 2) and batch.agent_mask.all()


def test_batch_rejects_empty_list():
    with pytest.raises(ValueError, match="empty"):
        SceneBatch.of([])


@pytest.mark.parametrize(
    ("t_obs", "t_fut"),
    [(T_OBS, 0), (T_OBS, T_FUT - 1), (T_OBS - 1, T_FUT + 1)],
)
def test_batch_rejects_different_step_counts(t_obs, t_fut):
    a = make_scene(3, seed=1)
    b = make_scene(3, t_obs=t_obs, t_fut=t_fut, seed=2)
    with pytest.raises(ValueError, match="differ"):
        SceneBatch.of([a, b])


def test_timing_of_many_equals_timing_of_each():
    rng = np.random.default_rng(0)
    lens = [50, 1, 20, 0, 2, 50, 1, 3]
    ts = [np.sort(rng.uniform(0, 10, n)) for n in lens]
    offsets = np.concatenate([[0], np.cumsum(lens)])
    dt = np.array([0.1, 0.1, 0.2, 0.1, 0.1, 0.05, 0.1, 0.1])
    many = Timing.of_many(np.concatenate(ts), offsets, dt)
    assert many == [Timing.of(t, d) for t, d in zip(ts, dt, strict=True)]
    assert Timing.of_many(np.zeros(0), np.zeros(1, np.int64), np.zeros(0)) == []
