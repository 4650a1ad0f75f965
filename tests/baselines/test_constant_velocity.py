"""Constant velocity on hand-made tracks, at both tasks: exact on straight lines, gaps, the
observed window, K = 1."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from baselines.constant_velocity import ConstantVelocity
from mpbench.core.contract import focal_truth
from mpbench.core.errors import MpbenchError
from mpbench.core.task import AV1, AV2
from mpbench.models.registry import create_model, model_info
from tests.models.helpers import EACH_TASK, cut, front_padded, task_scene
from tests.scenes import CITY_ORIGINS, make_scene

T_OBS, HORIZON = AV1.t_obs, AV1.horizon


@EACH_TASK
@pytest.mark.parametrize("origin", CITY_ORIGINS)
@pytest.mark.parametrize("seed", range(3))
def test_straight_line_at_constant_speed_is_exact(task, origin, seed):
    scenes = [
        task_scene(task, 4, origin=origin, seed=seed + 10 * i, scene_id=f"s{i}") for i in range(3)
    ]
    pred = ConstantVelocity(task).predict(scenes)
    assert pred.trajectories.shape == (3, 1, task.horizon, 2)
    assert pred.trajectories.dtype == np.float64
    truth = focal_truth(scenes, task.horizon)
    np.testing.assert_allclose(pred.trajectories[:, 0], truth, rtol=0, atol=1e-9)
    assert pred.scene_ids == ("s0", "s1", "s2")


@pytest.mark.parametrize(
    "missing",
    [[5, 6, 7], [0, 1, 2, 3], [T_OBS - 1], [T_OBS - 3, T_OBS - 2, T_OBS - 1], [0, 9, T_OBS - 1]],
    ids=["hole", "late start", "last step", "last three", "both ends and a hole"],
)
def test_gaps_in_the_observed_track_are_bridged(missing):
    """Missing observed steps (the last one too) do not bend the line: the velocity comes from
    the valid points, and the extrapolation counts the steps from the last valid one."""
    s = make_scene(3, seed=4)
    truth = focal_truth([s], AV1.horizon)[0]
    s.valid[s.focal, missing] = False
    s.xy[s.focal, missing] = np.nan
    pred = ConstantVelocity().predict([s])
    assert np.isfinite(pred.trajectories).all()
    np.testing.assert_allclose(pred.trajectories[0, 0], truth, rtol=0, atol=1e-9)


def test_a_single_valid_point_stands_still():
    s = make_scene(2, seed=5)
    s.valid[s.focal, : T_OBS - 1] = False
    s.xy[s.focal, : T_OBS - 1] = np.nan
    pred = ConstantVelocity().predict([s])
    np.testing.assert_array_equal(
        pred.trajectories[0, 0], np.repeat(s.xy[s.focal, T_OBS - 1][None], HORIZON, axis=0)
    )


def test_longer_observation_uses_the_last_t_obs_steps():
    """An Argoverse 2 scene (50 observed steps) at Argoverse 1's task: the last 20 are read."""
    s = make_scene(2, t_obs=50, t_fut=60, seed=6)
    s.xy[s.focal, :30] += 100.0  # anything before the last 20 observed steps is ignored
    pred = ConstantVelocity().predict([s])
    np.testing.assert_allclose(pred.trajectories[0, 0], focal_truth([s], 30)[0], rtol=0, atol=1e-9)
    long = ConstantVelocity(AV2).predict([s])  # at Argoverse 2's, all 50 and 60 ahead
    assert long.trajectories.shape == (1, 1, 60, 2)
    assert not np.allclose(long.trajectories[0, 0, :30], pred.trajectories[0, 0])


@EACH_TASK
def test_a_short_observation_reads_as_front_padded(task):
    """Fewer observed steps than the task reads: as if the missing ones were not observed."""
    s = cut(task_scene(task, 2, seed=7), 5, task.horizon)
    model = ConstantVelocity(task)
    a, b = model.predict([s]), model.predict([front_padded(s, task.t_obs - 5)])
    np.testing.assert_array_equal(a.trajectories, b.trajectories)
    np.testing.assert_allclose(a.trajectories[0, 0], focal_truth([s], task.horizon)[0], atol=1e-9)
    unseen = s.valid.copy()
    unseen[s.focal, :5] = False
    blind = dataclasses.replace(s, valid=unseen)
    with pytest.raises(MpbenchError, match=r"scene s: the focal agent has no valid point in the"):
        model.predict([blind])


@EACH_TASK
def test_k1_with_probability_one(task):
    m = create_model("constant_velocity", task=task)
    assert m.task == task and (m.t_obs, m.horizon) == (task.t_obs, task.horizon)
    assert m.modes == 1 == model_info("constant_velocity").modes
    assert not hasattr(m, "fit")  # nothing to learn: the runner loads no train split
    pred = m.predict([task_scene(task, 2, seed=s, scene_id=f"x{s}") for s in range(4)])
    assert pred.trajectories.shape == (4, 1, task.horizon, 2)
    np.testing.assert_array_equal(pred.probabilities, np.ones((4, 1)))
