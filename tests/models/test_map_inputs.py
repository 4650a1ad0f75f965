"""What the map gives the torch models, at both tasks: goal points at the task's horizon for the
goal variants, lane or boundary polylines of t_obs vectors for VectorNet."""

from __future__ import annotations

import dataclasses
import importlib

import numpy as np
import pytest
import torch

from mpbench.maps.provider import MapLookup
from mpbench.models.goals import GoalSettings, goal_points_batch
from tests.models.helpers import EACH_TASK, GOALS, fresh


@EACH_TASK
@pytest.mark.parametrize("name", GOALS)
def test_goal_models_take_the_goals_of_their_task(name, task, scenes_of, maps):
    model = fresh(name, task)
    scenes = scenes_of(task)[:3]
    settings = GoalSettings(n_goals=model.config["n_goals"]).for_task(task)
    assert settings.horizon_s == task.seconds[1] and settings.t_obs == task.t_obs
    for lookup in (None, maps):  # without maps: the documented constant-velocity line
        batch = model.encode(scenes, lookup)
        np.testing.assert_array_equal(
            batch.inputs[2].numpy(), goal_points_batch(scenes, lookup, settings)
        )
        assert np.isfinite(model.predict(scenes, lookup).trajectories).all()


def test_goal_points_reach_further_at_a_longer_horizon(scenes_of, maps):
    """The same scenes (cut to Argoverse 1's window) get goal points twice as far ahead, about,
    for Argoverse 2's 6 s as for Argoverse 1's 3 s, with no map."""
    from mpbench.core.task import AV1, AV2

    scenes = scenes_of(AV2)[:4]
    near = goal_points_batch(scenes, None, GoalSettings().for_task(AV1))
    far = goal_points_batch(scenes, None, GoalSettings().for_task(AV2))
    reach = np.linalg.norm(far, axis=-1).max(axis=1) / np.linalg.norm(near, axis=-1).max(axis=1)
    assert (reach > 1.5).all(), reach


@pytest.mark.parametrize("name", GOALS)
def test_goal_models_take_the_goals_they_are_given(name, val, maps, monkeypatch):
    goals = importlib.import_module("mpbench.models.goals")
    seen = []

    def stub(scenes, maps=None, settings=None):
        seen.append(maps)
        rng = np.random.default_rng(len(scenes))
        return rng.uniform(-20, 40, (len(scenes), 7, 2)).astype(np.float32)

    monkeypatch.setattr(goals, "goal_points_batch", stub)
    model = fresh(name)
    before = model.predict(val[:2], maps)
    assert seen == [maps] and model.encode(val[:2], maps).inputs[2].shape == (2, 7, 2)
    monkeypatch.setattr(goals, "goal_points_batch", lambda s, m=None, settings=None: stub(s) + 5)
    after = model.predict(val[:2], maps)
    assert np.abs(after.trajectories - before.trajectories).max() > 1e-4


class _Maps:
    """A lookup that serves each scene's own map through `change`."""

    def __init__(self, maps, change):
        self.maps, self.change = maps, change

    def lookup(self, scene):
        m = self.maps.lookup(scene).map
        return MapLookup(None if m is None else self.change(m), "test")


@EACH_TASK
def test_vectornet_with_and_without_centre_lines(task, scenes_of, maps):
    from baselines.vectornet import BOUNDARY, LANE

    model = fresh("vectornet", task)
    scenes = scenes_of(task)[:4]
    plain = _Maps(maps, lambda m: dataclasses.replace(m, centerlines=()))
    kinds = {}
    for label, lookup in (("lanes", maps), ("boundary", plain), ("none", None)):
        poly = model.encode(scenes, lookup).inputs[0]
        assert poly.shape[2] == task.t_obs  # vectors per polyline, map polylines too
        kinds[label] = (poly[..., LANE].sum().item(), poly[..., BOUNDARY].sum().item())
        pred = model.predict(scenes, lookup)
        assert np.isfinite(pred.trajectories).all()
        np.testing.assert_allclose(pred.probabilities.sum(axis=1), 1.0, atol=1e-9)
    assert kinds["lanes"][0] > 0 and kinds["lanes"][1] == 0
    assert kinds["boundary"][0] == 0 and kinds["boundary"][1] > 0
    assert kinds["none"] == (0, 0)
    # boundary vectors lie on the edge of the drivable area: drivable and not within 1.5 m
    s = scenes[0]
    poly = model.encode([s], plain).inputs[0]
    ends = poly[0][(poly[0, ..., BOUNDARY] > 0)][:, 2:4].double().numpy()
    city = s.frame().to_city(ends)
    m = maps.lookup(s).map
    around = city[:, None] + 1.5 * np.array([[1, 0], [-1, 0], [0, 1], [0, -1], [0, 0]])
    inside = m.contains(around)
    assert inside.any(axis=1).mean() > 0.95 and (~inside).any(axis=1).mean() > 0.95


@EACH_TASK
def test_vectornet_map_polylines_hold_up_to_t_obs_vectors_each(task, scenes_of, maps):
    """A lane is cut into pieces of up to V = t_obs vectors, spaced `spacing_m` apart, so longer
    windows give fewer, longer map polylines; the order feature runs 0 .. 1 over V."""
    from baselines.vectornet import LANE, vector_mask

    model = fresh("vectornet", task)
    poly = model.encode(scenes_of(task)[:1], maps).inputs[0][0].numpy()
    lanes = poly[poly[:, 0, LANE] > 0]
    n = vector_mask(lanes).sum(axis=1)
    assert n.max() == task.t_obs and n.min() >= 1
    full = lanes[n == task.t_obs]
    np.testing.assert_allclose(full[:, -1, 8], 1.0, atol=1e-6)
    step = np.linalg.norm(full[:, :, 2:4] - full[:, :, 0:2], axis=-1)
    spacing = model.map_settings.spacing_m
    assert (step <= spacing + 1e-3).all()  # a line's last vector may be shorter
    np.testing.assert_allclose(step[:, :-1], spacing, atol=0.01)  # chords of bends: shorter


@EACH_TASK
def test_vectornet_example_inputs_have_map_polylines(task):
    """The example map holds the same length of lane at every task, in polylines of t_obs."""
    from baselines.vectornet import EXAMPLE_MAP_VECTORS, LANE

    model = fresh("vectornet", task)
    poly, vmask, pmask = model.example_inputs(3)
    v, n_map = task.t_obs, model.config["example_map_polylines"]
    assert poly.shape == (1, 3 + n_map, v, 9)
    assert pmask.all() and vmask.shape == poly.shape[:3]
    assert abs(int(vmask[0, 3:].sum()) - EXAMPLE_MAP_VECTORS) <= v / 2
    assert (poly[0, 3:, :, LANE] == 1).all()
    assert model.example_inputs(3, n_polylines=0)[0].shape == (1, 3, v, 9)
    assert fresh("vectornet", task, example_map_polylines=5).example_inputs(1)[0].shape[1] == 6


VARIANTS = [
    {"velocity": True},
    {"mode_queries": True},
    {"velocity": True, "mode_queries": True},
    {"cv_anchor": True, "focal_steps": 1},
    {"mode_queries": True, "score_endpoints": True},
    {"score_endpoints": True, "focal_steps": 20},
]


@pytest.mark.parametrize("options", VARIANTS)
def test_vectornet_variants_keep_the_contract(options):
    from mpbench.models.registry import create_model

    model = create_model("vectornet", pretrained=False, **options)
    traj, logits = model.module(*model.example_inputs(7, n_polylines=5))
    assert traj.shape == (1, 6, model.task.horizon, 2) and logits.shape == (1, 6)
    assert all(model.config[k] == v for k, v in options.items())
    # the displacement (dx, dy) is two more features of each vector
    if options.get("velocity"):
        assert model.module.subgraph[0].lin.in_features == 11


def test_vectornet_scores_modes_from_their_end_points():
    """With score_endpoints a mode's logit is the scorer's on (context, that mode's end point):
    the regression head gets no gradient from the logits, the scorer does."""
    from mpbench.models.registry import create_model

    model = create_model("vectornet", pretrained=False, focal_steps=3)
    assert model.config["score_endpoints"]  # the default
    net = model.module
    inputs = model.example_inputs(4, n_polylines=3)
    _, logits = net(*inputs)
    logits.sum().backward()
    head = [m for m in net.head.modules() if isinstance(m, torch.nn.Linear)]
    assert head[-1].weight.grad is None or not head[-1].weight.grad.abs().any()
    assert net.scorer[0].weight.grad.abs().sum() > 0
    assert head[0].in_features == 3 * model.config["hidden"] + 6  # + the last 3 steps


def test_vectornet_defaults_are_the_ablations_recipe_and_old_checkpoints_still_load(tmp_path):
    """The defaults read the focal agent's whole track; a checkpoint written before the head
    options existed (its config without them) loads as the first recipe, all of them off."""
    from mpbench.models.registry import create_model

    model = create_model("vectornet", pretrained=False)
    assert model.config["focal_steps"] == model.task.t_obs
    old = create_model("vectornet", pretrained=False, **model.legacy_config)
    config = {k: v for k, v in old.config.items() if k not in model.legacy_config}
    torch.save(
        {"model": "vectornet", "config": config, "state_dict": old.module.state_dict()},
        tmp_path / "old.pt",
    )
    loaded = create_model("vectornet", checkpoint=tmp_path / "old.pt")
    assert loaded.config["focal_steps"] == 0 and not loaded.config["velocity"]
    inputs = old.example_inputs(3, n_polylines=2)
    assert torch.equal(loaded.module(*inputs)[0], old.module(*inputs)[0])


@pytest.mark.parametrize("steps", [-1, 21])
def test_vectornet_rejects_focal_steps_beyond_the_window(steps):
    from mpbench.core.errors import MpbenchError
    from mpbench.models.registry import create_model

    with pytest.raises(MpbenchError, match="focal_steps must be 0 to t_obs"):
        create_model("vectornet", pretrained=False, focal_steps=steps)


def test_vectornet_head_reads_the_focal_agents_own_steps():
    """focal_steps n: the head's input ends with the focal agent's last n displacements."""
    from mpbench.models.registry import create_model

    model = create_model("vectornet", pretrained=False, focal_steps=2)
    net, inputs = model.module, model.example_inputs(2, n_polylines=1)
    seen = {}
    first = next(m for m in net.head.modules() if isinstance(m, torch.nn.Linear))
    first.register_forward_pre_hook(lambda _m, args: seen.update(x=args[0]))
    net(*inputs)
    poly = inputs[0]
    want = (poly[:, 0, -2:, 2:4] - poly[:, 0, -2:, 0:2]).flatten(1)
    assert (seen["x"][:, -4:] == want).all()
