"""The nearest-neighbour baselines on tracks and lanes built in code, at Argoverse 1's task (the
official baseline's sizes) and, where the sizes matter, at Argoverse 2's."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.neighbors import KNeighborsRegressor
from threadpoolctl import threadpool_limits

from baselines._knn import GRID, NotFittedError, fill_gaps, focal_future, focal_observed
from baselines.nearest_neighbour import NearestNeighbour, normalising_frame
from baselines.nearest_neighbour_map import (
    NO_CENTERLINES,
    NO_LANE,
    NO_MAP,
    LaneIndex,
    LanePath,
    NearestNeighbourMap,
)
from mpbench.core.contract import focal_truth
from mpbench.core.errors import MpbenchError
from mpbench.core.scene import NO_CATEGORY, AgentFrame, Scene
from mpbench.core.task import AV1, AV2, Task
from mpbench.maps.provider import MapLookup
from mpbench.maps.raster import DrivableMap
from tests.models.helpers import EACH_TASK, cut
from tests.scenes import CITY_ORIGINS, DT

T_OBS, HORIZON = AV1.t_obs, AV1.horizon
T = T_OBS + HORIZON


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """scikit-learn spreads its small neighbour searches over OpenMP threads, which crawl when
    another process keeps the cores busy (8x slower here): one thread keeps the tests fast."""
    with threadpool_limits(1):
        yield


def track_scene(
    xy: np.ndarray, scene_id: str, valid: np.ndarray | None = None, t_obs: int = T_OBS
) -> Scene:
    """A scene of one (focal) agent following `xy` (T, 2), city frame, `t_obs` steps observed."""
    valid = np.ones(len(xy), bool) if valid is None else valid
    xy = np.where(valid[:, None], xy, np.nan)[None]
    return Scene(
        source="synthetic",
        scene_id=scene_id,
        city="PIT",
        xy=xy,
        valid=valid[None],
        t_obs=t_obs,
        track_ids=np.array(["focal"]),
        object_types=np.array(["AGENT"]),
        categories=np.full(1, NO_CATEGORY, np.int8),
        focal=0,
        av=-1,
        timestamps=DT * np.arange(len(xy[0])),
        dt=DT,
    )


def curvy_track(rng: np.random.Generator, origin=CITY_ORIGINS[0], steps: int = T) -> np.ndarray:
    """A car's path (steps, 2): random speed, heading, acceleration and yaw rate."""
    v = rng.uniform(2, 15) + rng.uniform(-1.5, 1.5) * DT * np.arange(steps)
    yaw = rng.uniform(-np.pi, np.pi) + rng.uniform(-0.3, 0.3) * DT * np.arange(steps)
    step = DT * np.maximum(v, 0)[:, None] * np.stack([np.cos(yaw), np.sin(yaw)], -1)
    return np.asarray(origin) + rng.uniform(-300, 300, 2) + np.cumsum(step, axis=0)


def curvy_scenes(
    n: int, seed: int, prefix: str = "c", task: Task = AV1, extra_obs: int = 0, extra_fut: int = 0
) -> list[Scene]:
    """n scenes of one curvy track each, of the task's length (plus extra steps)."""
    rng = np.random.default_rng(seed)
    t_obs = task.t_obs + extra_obs
    steps = t_obs + task.horizon + extra_fut
    return [
        track_scene(curvy_track(rng, steps=steps), f"{prefix}{i:03d}", t_obs=t_obs)
        for i in range(n)
    ]


def moved(scene: Scene, angle: float, shift, scene_id: str) -> Scene:
    """The scene turned by `angle` about its focal agent's first point and shifted by `shift`."""
    frame = AgentFrame(origin=scene.xy[0, 0], heading=-angle)
    xy = frame.to_local(scene.xy[0]) + scene.xy[0, 0] + np.asarray(shift)
    return track_scene(xy, scene_id, scene.valid[0])


# ------------------------------------------------------------------ normalisation and gaps


@pytest.mark.parametrize("origin", CITY_ORIGINS)
@pytest.mark.parametrize("seed", range(4))
def test_normalisation_round_trip(origin, seed):
    track = curvy_track(np.random.default_rng(seed), origin)
    frame = normalising_frame(track[:T_OBS])
    local = frame.to_local(track)
    np.testing.assert_allclose(local[0], 0.0, atol=1e-9)  # first observed point at the origin
    assert abs(local[T_OBS - 1, 1]) < 1e-9 and local[T_OBS - 1, 0] > 0  # last observed on +x
    np.testing.assert_allclose(frame.to_city(local), track, rtol=0, atol=1e-9)


def test_normalisation_of_a_standing_agent_does_not_rotate():
    frame = normalising_frame(np.full((T_OBS, 2), 1234.5))
    assert frame.heading == 0.0


def test_gaps_are_filled_linearly_from_the_observed_window_only():
    xy = np.stack([np.arange(T) ** 1.5, np.zeros(T)], axis=1) + CITY_ORIGINS[1]
    valid = np.ones(T, bool)
    valid[[0, 1, 7, 8, T_OBS - 1]] = False  # late start, a hole, the last observed step
    s = track_scene(xy, "gaps", valid)
    obs = focal_observed(s, T_OBS)
    idx = np.flatnonzero(valid[:T_OBS])
    np.testing.assert_allclose(obs[:, 0], np.interp(np.arange(T_OBS), idx, xy[idx, 0]), atol=1e-9)
    np.testing.assert_array_equal(obs[:2], np.repeat(xy[2:3], 2, axis=0))  # held at the start
    np.testing.assert_array_equal(obs[-1], xy[T_OBS - 2])  # held at the end: no future used
    mid = fill_gaps(xy, valid, np.array([7.5]))[0]  # halfway between steps 6 and 9
    np.testing.assert_allclose(mid, xy[6] + (xy[9] - xy[6]) * 1.5 / 3, rtol=0, atol=1e-9)
    # The future's interior gaps are filled; a future whose last step is missing is unusable.
    s.valid[0, T_OBS + 3] = False
    fut = focal_future(s, T_OBS, HORIZON)
    np.testing.assert_allclose(fut[3], (xy[T_OBS + 2] + xy[T_OBS + 4]) / 2, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(fut[4:], xy[T_OBS + 4 :])
    s.valid[0, T_OBS + HORIZON - 1] = False
    assert focal_future(s, T_OBS, HORIZON) is None


def test_gappy_scenes_fit_and_predict():
    scenes = curvy_scenes(20, seed=1)
    for i, s in enumerate(scenes[::3]):
        s.valid[0, [i % T_OBS, (5 * i) % T_OBS]] = False
    scenes[0].valid[0, T - 1] = False  # no usable future: left out of the bank
    model = NearestNeighbour()
    model.fit(scenes)
    assert model.skipped_ == 1 and model.bank_summary()["trajectories"] == 19
    pred = model.predict(scenes)
    assert np.isfinite(pred.trajectories).all()


# ------------------------------------------------------------------ nearest neighbour


def test_a_training_trajectory_returns_its_own_future_first():
    train = curvy_scenes(40, seed=2)
    model = NearestNeighbour()
    model.fit(train)
    q = train[7]
    shifted = moved(q, angle=1.1, shift=(-523.0, 311.0), scene_id="moved")
    pred = model.predict([q, shifted])
    top = np.argmax(pred.probabilities, axis=1)
    assert list(top) == [0, 0]
    np.testing.assert_allclose(pred.trajectories[0, 0], focal_truth([q], 30)[0], rtol=0, atol=1e-9)
    # Normalisation makes the match invariant to where and which way the track runs.
    np.testing.assert_allclose(pred.trajectories[1, 0], focal_truth([shifted], 30)[0], atol=1e-6)


@EACH_TASK
def test_k1_is_the_nearest_neighbour_and_probabilities_rank_the_modes(task):
    train = curvy_scenes(50, seed=3, task=task)
    val = curvy_scenes(10, seed=4, prefix="v", task=task)
    model = NearestNeighbour(task)
    model.fit(train)
    pred = model.predict(val)
    assert pred.trajectories.shape == (10, 6, task.horizon, 2)
    x_train, y_train = model.training_set(train)
    for i, s in enumerate(val):
        x, frame, last = model.encode(focal_observed(s, task.t_obs))
        dist = np.linalg.norm(x_train - x, axis=1)
        order = np.argsort(dist)
        best = int(np.argmax(pred.probabilities[i]))
        expected = frame.to_city(last + y_train[order[0]].reshape(task.horizon, 2))
        np.testing.assert_allclose(pred.trajectories[i, best], expected, rtol=0, atol=1e-9)
        # All six modes are the six nearest futures, nearest first, probabilities decreasing.
        for k in range(6):
            exp = frame.to_city(last + y_train[order[k]].reshape(task.horizon, 2))
            np.testing.assert_allclose(pred.trajectories[i, k], exp, rtol=0, atol=1e-9)
        p = pred.probabilities[i]
        assert np.all(np.diff(p) <= 0) and abs(p.sum() - 1) < 1e-12
        np.testing.assert_allclose(p, (1 / dist[order[:6]]) / (1 / dist[order[:6]]).sum())


def test_cross_validation_sees_the_train_split_only(monkeypatch):
    train, val = curvy_scenes(40, seed=5), curvy_scenes(8, seed=6, prefix="v")
    seen = []
    original = KNeighborsRegressor.fit

    def spy(self, x, y):
        seen.append(np.array(x))
        return original(self, x, y)

    monkeypatch.setattr(KNeighborsRegressor, "fit", spy)
    model = NearestNeighbour()
    model.fit(train)
    x_train = model.training_set(train)[0]
    x_val = np.stack([model.encode(focal_observed(s, T_OBS))[0] for s in val])
    n_fits = len(seen)
    assert n_fits == 5 * len(model.cv_results_) + 1  # 5 folds per grid value, then the refit
    for x in seen:
        assert (x[:, None, :] == x_train[None]).all(-1).any(1).all()  # train rows only
        assert not (x[:, None, :] == x_val[None]).all(-1).any()
    assert len(seen[-1]) == len(train)  # the refit: the whole train split
    model.predict(val)
    assert len(seen) == n_fits  # predicting fits nothing
    # The choice is the grid value of the lowest cross-validated ADE.
    grid = [r["n_neighbors"] for r in model.cv_results_]
    assert grid == [k for k in GRID if k <= 32]  # a fold trains on 32 of the 40
    best = min(model.cv_results_, key=lambda r: (r["ade_m"], r["n_neighbors"]))
    assert model.n_neighbors_ == best["n_neighbors"] and best["rank"] == 1


def test_cross_validation_picks_many_neighbours_when_futures_are_noise():
    """Observed tracks alike, futures unrelated to them: averaging many beats the nearest."""
    rng = np.random.default_rng(7)
    scenes = []
    for i in range(60):
        xy = np.stack([10 * DT * np.arange(T), np.zeros(T)], axis=1)
        xy[:T_OBS] += rng.normal(0, 0.05, (T_OBS, 2))
        xy[T_OBS:, 1] += rng.uniform(-5, 5) * np.linspace(0, 1, HORIZON)
        scenes.append(track_scene(xy + CITY_ORIGINS[2], f"n{i}"))
    model = NearestNeighbour()
    model.fit(scenes)
    assert model.n_neighbors_ >= 16
    ade = {r["n_neighbors"]: r["ade_m"] for r in model.cv_results_}
    assert ade[model.n_neighbors_] < ade[1]


def test_fewer_than_six_training_scenes_raise():
    model = NearestNeighbour()
    with pytest.raises(NotFittedError):
        model.predict(curvy_scenes(2, seed=8))
    with pytest.raises(ValueError, match="needs at least 6 training scenes"):
        model.fit(curvy_scenes(5, seed=8))
    with pytest.raises(ValueError, match="needs at least 6 training scenes"):
        NearestNeighbourMap().fit(curvy_scenes(5, seed=8))
    model.fit(curvy_scenes(6, seed=8))  # six is enough: the grid shrinks to what a fold holds
    assert model.n_neighbors_ in (1, 2, 4)
    assert model.predict(curvy_scenes(3, seed=9)).trajectories.shape == (3, 6, HORIZON, 2)


@pytest.mark.parametrize("task, features, targets", [(AV1, 38, 60), (AV2, 98, 120)])
def test_bank_summary_counts_what_is_stored(task, features, targets):
    """(dx, dy) of the t_obs - 1 observed steps, (x, y) of the horizon's points."""
    model = NearestNeighbour(task)
    model.fit(curvy_scenes(30, seed=10, task=task))
    s = model.bank_summary()
    assert s["trajectories"] == 30 and s["features"] == features and s["targets"] == targets
    assert s["bytes"] == 30 * (features + targets) * 8


@EACH_TASK
def test_history_before_the_window_and_future_after_the_horizon_are_not_read(task):
    long = curvy_scenes(30, seed=14, task=task, extra_obs=9, extra_fut=4)
    short = [cut(s, task.t_obs, task.horizon) for s in long]
    for s in long:
        s.xy[:, :9] += 300.0  # before the window
    a, b = NearestNeighbour(task), NearestNeighbour(task)
    a.fit(long)
    b.fit(short)
    np.testing.assert_array_equal(a.predict(long).trajectories, b.predict(short).trajectories)


@EACH_TASK
def test_fewer_observed_steps_than_the_task_reads_is_a_one_line_error(task):
    model = NearestNeighbour(task)
    model.fit(curvy_scenes(10, seed=15, task=task))
    s = cut(curvy_scenes(1, seed=16, prefix="short", task=task)[0], task.t_obs - 1, task.horizon)
    want = rf"scene short000: {task.t_obs - 1} observed steps, the model reads {task.t_obs}$"
    with pytest.raises(MpbenchError, match=want):
        model.predict([s])
    with pytest.raises(MpbenchError, match=want):
        NearestNeighbour(task).fit([s] * 8)


def test_regress_is_the_cross_validated_regressor():
    train, val = curvy_scenes(30, seed=11), curvy_scenes(4, seed=12, prefix="v")
    model = NearestNeighbour(grid=(3,))
    model.fit(train)
    assert model.n_neighbors_ == 3
    x, y = model.training_set(train)
    ref = KNeighborsRegressor(n_neighbors=3, weights="distance").fit(x, y)
    for s, out in zip(val, model.regress(val), strict=True):
        q, frame, last = model.encode(focal_observed(s, T_OBS))
        expected = frame.to_city(last + ref.predict(q[None])[0].reshape(HORIZON, 2))
        np.testing.assert_allclose(out, expected, rtol=0, atol=1e-9)


# ------------------------------------------------------------------ centre-line geometry


def bend(angle: float = 0.0, origin=CITY_ORIGINS[0], straight=80.0, radius=25.0) -> np.ndarray:
    """A lane (N, 2), ~1 m spacing: `straight` m along +x, a 90-degree left turn of `radius`,
    `straight` m along +y; then turned by `angle` and moved to `origin`."""
    a = np.stack([np.arange(0, straight, 1.0), np.zeros(int(straight))], axis=1)
    th = np.linspace(0, np.pi / 2, int(radius * np.pi / 2) + 1)
    arc = np.stack([straight + radius * np.sin(th), radius * (1 - np.cos(th))], axis=1)
    b = np.stack([np.full(int(straight), straight + radius), radius + np.arange(1, straight + 1)])
    lane = np.concatenate([a, arc, b.T])
    c, s = np.cos(angle), np.sin(angle)
    return lane @ np.array([[c, s], [-s, c]]) + np.asarray(origin)


def test_lane_path_coordinates_round_trip():
    straight = LanePath.of(np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]]) + CITY_ORIGINS[0])
    pts = np.array([[3.0, 2.0], [15.0, -1.5], [-4.0, 1.0], [27.0, -3.0]]) + CITY_ORIGINS[0]
    nt = straight.to_nt(pts)
    np.testing.assert_allclose(nt, [[3, 2], [15, -1.5], [-4, 1], [27, -3]], atol=1e-9)
    np.testing.assert_allclose(straight.to_xy(nt), pts, rtol=0, atol=1e-9)  # ends extended
    curve = LanePath.of(bend(0.7))
    rng = np.random.default_rng(0)
    t = rng.uniform(0, curve.length, 50)
    nt = np.stack([t, rng.uniform(-2, 2, 50)], axis=1)
    back = curve.to_nt(curve.to_xy(nt))
    np.testing.assert_allclose(back, nt, atol=0.1)  # corners of a 1 m polyline


def test_lane_index_heads_the_agents_way_and_chains_lines():
    east = np.stack([np.arange(0.0, 50.0), np.zeros(50)], axis=1) + CITY_ORIGINS[0]
    west = east[::-1] + np.array([0.0, 3.5])  # the other direction, one lane over
    after = np.stack([np.arange(50.0, 120.0), np.zeros(70)], axis=1) + CITY_ORIGINS[0]
    index = LaneIndex((east, west, after))
    p = CITY_ORIGINS[0] + np.array([30.0, 2.0])  # nearer the westbound line
    assert index.nearest(p, np.array([1.0, 0.0]), 5.0)[0] == 0
    assert index.nearest(p, np.array([-1.0, 0.0]), 5.0)[0] == 1
    assert index.nearest(p, None, 5.0)[0] == 1
    assert index.nearest(p + np.array([0.0, 10.0]), None, 5.0) is None
    path = index.path(0, p, ahead_m=60.0, behind_m=10.0)
    assert path.length == pytest.approx(119.0)  # east, then the line that starts at its end


# ------------------------------------------------------------------ nearest neighbour + map


class SceneMaps:
    """A map per scene id, as the map providers' `lookup(scene).map`."""

    def __init__(self, maps: dict):
        self.maps = maps

    def lookup(self, scene: Scene) -> MapLookup:
        return MapLookup(self.maps.get(scene.scene_id), "test")


def lane_map(lane: np.ndarray | None) -> DrivableMap:
    lo, hi = (lane.min(0), lane.max(0)) if lane is not None else ((0, 0), (10, 10))
    lines = (lane,) if lane is not None else ()
    return DrivableMap.empty(
        "PIT", (*np.subtract(lo, 10), *np.add(hi, 10)), 10.0, centerlines=lines
    )


def bend_scenes(n: int, seed: int, prefix: str, task: Task = AV1) -> tuple[list[Scene], SceneMaps]:
    """Cars following a lane at constant speed, the bend ahead of them at a varying distance
    (at Argoverse 1's task, observed on its straight part); every lane turned and placed
    differently."""
    rng = np.random.default_rng(seed)
    scenes, maps = [], {}
    for i in range(n):
        lane = bend(rng.uniform(-np.pi, np.pi), CITY_ORIGINS[0] + rng.uniform(-500, 500, 2))
        s_lane = np.concatenate([[0], np.cumsum(np.hypot(*np.diff(lane, axis=0).T))])
        steps = np.arange(task.t_obs + task.horizon)
        arc = rng.uniform(15, 55) + rng.uniform(8, 12) * DT * steps
        xy = np.stack([np.interp(arc, s_lane, lane[:, k]) for k in range(2)], axis=1)
        sid = f"{prefix}{i:03d}"
        scenes.append(track_scene(xy, sid, t_obs=task.t_obs))
        maps[sid] = lane_map(lane)
    return scenes, SceneMaps(maps)


def ade_of(pred, scenes) -> tuple[float, float]:
    """(top-1 ADE, minADE of the min-FDE mode) in metres."""
    truth = focal_truth(scenes, pred.trajectories.shape[2])
    d = np.linalg.norm(pred.trajectories - truth[:, None], axis=-1)
    rows = np.arange(len(scenes))
    top = d[rows, np.argmax(pred.probabilities, axis=1)].mean()
    return float(top), float(d[rows, np.argmin(d[..., -1], axis=1)].mean())


@EACH_TASK
def test_centre_line_features_follow_a_bend_the_plain_model_cannot_see(task):
    train, train_maps = bend_scenes(60, seed=20, prefix="t", task=task)
    val, val_maps = bend_scenes(12, seed=21, prefix="v", task=task)
    plain, lane = NearestNeighbour(task), NearestNeighbourMap(task)
    plain.fit(train)
    lane.fit(train, train_maps)
    assert lane.fit_fallbacks_ == 0 and lane.lane_bank_ is not None
    p_plain, p_lane = plain.predict(val), lane.predict(val, val_maps)
    assert lane.fallbacks_ == 0
    (top_plain, min_plain), (top_lane, min_lane) = ade_of(p_plain, val), ade_of(p_lane, val)
    assert top_lane < 0.5 and top_lane < 0.3 * top_plain
    assert min_lane <= min_plain


def test_map_variant_falls_back_to_plain_and_counts_it():
    train, val = curvy_scenes(30, seed=12), curvy_scenes(6, seed=13, prefix="v")
    plain = NearestNeighbour()
    plain.fit(train)
    model = NearestNeighbourMap()
    model.fit(train)  # no maps at all
    assert model.lane_bank_ is None and model.fit_fallbacks_ == 30
    pred = model.predict(val)
    assert model.fallbacks_ == 6
    assert model.fallback_reasons_["predict: fewer than 6 train lanes"] == 6
    np.testing.assert_array_equal(pred.trajectories, plain.predict(val).trajectories)
    assert model.n_neighbors_ == plain.n_neighbors_


def test_map_variant_mixes_lanes_and_fallbacks_by_scene():
    train, train_maps = bend_scenes(30, seed=22, prefix="t")
    val, val_maps = bend_scenes(6, seed=23, prefix="v")
    val_maps.maps[val[0].scene_id] = None
    val_maps.maps[val[1].scene_id] = lane_map(None)  # a map without centre lines
    far = val_maps.maps[val[2].scene_id].centerlines[0] + 50.0  # the only lane 70 m away
    val_maps.maps[val[2].scene_id] = lane_map(far)
    model = NearestNeighbourMap()
    model.fit(train, train_maps)
    pred = model.predict(val, val_maps)
    assert model.fallbacks_ == 3
    reasons = {k: v for k, v in model.fallback_reasons_.items() if v}
    assert reasons == {
        f"predict: {NO_MAP}": 1,
        f"predict: {NO_CENTERLINES}": 1,
        f"predict: {NO_LANE}": 1,
    }
    np.testing.assert_array_equal(pred.trajectories[:3], model.plain_.predict(val[:3]).trajectories)
    model.predict(val[:1], val_maps)
    assert model.fallbacks_ == 4  # counted over every predict call since fit
    summary = model.bank_summary()
    assert summary["lane"]["trajectories"] == 30 and summary["plain"]["trajectories"] == 30
    assert summary["bytes"] == summary["lane"]["bytes"] + summary["plain"]["bytes"]
    # what the accuracy table notes: the same split, counted over the scored scenes alone
    use = model.lane_use(val, val_maps)
    assert use == {"centre line": 3, NO_MAP: 1, NO_CENTERLINES: 1, NO_LANE: 1}
    (note,) = model.accuracy_notes(val, val_maps)
    assert note.startswith("centre lines for 3 of 6 scenes scored; 3 fell back")


def test_the_lane_path_reaches_as_far_as_the_task_looks():
    """100 m ahead for 3 s predicted and 60 m behind for 2 s observed (the values the map
    variant was written for), in proportion at other tasks."""
    av1, av2 = NearestNeighbourMap(AV1), NearestNeighbourMap(AV2)
    assert (av1.ahead_m, av1.behind_m) == (100.0, 60.0)
    assert (av2.ahead_m, av2.behind_m) == pytest.approx((200.0, 150.0))
    assert NearestNeighbourMap(AV2, ahead_m=50.0).ahead_m == 50.0
