"""Every torch model in the registry, at both built-in tasks (Argoverse 1's 20 -> 30 steps and
Argoverse 2's 50 -> 60): sizes, shapes for 1 to 512 agents, the observed window and the horizon,
invariance to the other agents' order and to padding, focal identification, probabilities."""

from __future__ import annotations

import contextlib
import dataclasses
import re
import sys

import numpy as np
import pytest
import torch

from mpbench.core.errors import MpbenchError
from mpbench.core.task import AV1, AV2, Task
from mpbench.models.base import to_city
from mpbench.models.registry import create_model, list_models, model_info
from mpbench.profile.inputs import reads_map_polylines
from tests.models.helpers import (
    EACH_TASK,
    TORCH,
    cut,
    fresh,
    front_padded,
    maps_for,
    permuted,
    task_scene,
)

#: Parameter counts each model's docstring states must fall in (the paper's class).
SIZE_RANGE = {
    "lstm_mhsa": (10_000, 50_000),
    "lstm_mhsa_goals": (10_000, 50_000),
    "set_transformer": (80_000, 140_000),
    "set_transformer_goals": (80_000, 160_000),
    "set_transformer_paper": (100_605, 100_605),  # the authors' class, layer for layer
    "vectornet": (50_000, 100_000),
}


#: The same for the reference architectures (family "reference"; their docstrings state them).
REFERENCE_SIZE_RANGE = {
    "r18_k3_c1_r100": (11_000_000, 12_000_000),
    "r18_k3_c1_r400": (11_000_000, 12_000_000),
    "home": (2_000_000, 8_000_000),
    "gohome": (100_000, 1_000_000),
    "ctsconv": (300_000, 2_000_000),
}


def test_the_paper_models_and_vectornet_are_registered():
    assert set(SIZE_RANGE) <= set(TORCH)
    assert set(list_models(family="ours")) == set(SIZE_RANGE) - {"vectornet"}
    vn = model_info("vectornet")
    assert (vn.input_kind, vn.modes, vn.needs_map) == ("Map + Traj.", 6, True)
    assert vn.qualname == "baselines.vectornet"


@pytest.mark.parametrize("name", TORCH)
def test_parameter_count_is_stated_and_in_range(name):
    model = fresh(name)
    n = model.n_parameters()
    lo, hi = {**SIZE_RANGE, **REFERENCE_SIZE_RANGE}.get(name, (1, 10**6))
    assert lo <= n <= hi, f"{name}: {n:,} parameters"
    doc = sys.modules[model.module.__module__].__doc__
    stated = re.search(rf"`{name}`[^`]*?([\d,]+) parameters", doc)
    assert stated and int(stated.group(1).replace(",", "")) == n, f"{name}: docstring vs {n:,}"
    assert not hasattr(model, "fit"), "torch models train with `mpbench train`, not fit"


def _extra_weights(name: str, a: Task, b: Task) -> int:
    """Weights a model of task b has beyond one of task a, by the architectures' docstrings:
    the Set Transformer's token embedding reads 5 values per observed step and its trajectory
    head gives 2 per future step and mode; VectorNet's head gives 2 H + 1 outputs a mode and
    reads 2 values per observed step (twice: the head and the mode scorer); the LSTMs run over
    time and have the same weights at every task."""
    c = fresh(name).config
    dt, dh = b.t_obs - a.t_obs, b.horizon - a.horizon
    if name.startswith("r18_"):  # the stem reads 3 channels per step; one FC of 2 H
        return 3 * dt * 64 * 7 * 7 + (512 + 1) * 2 * dh
    if name == "home":  # the raster has 2 channels per step; completion gives 2 H
        return 2 * dt * 32 * 3 * 3 + (c["dim"] + 1) * 2 * dh
    if name == "gohome":
        return (c["dim"] + 1) * 2 * dh
    if name == "ctsconv":  # each car's features are 3 per observed step (first layer)
        return 3 * dt * (8 * 8 * 32 + 32)
    if name == "set_transformer_paper":  # the first ISAB's k, v and q read 2 values a step
        return 3 * 2 * (b.t_obs - a.t_obs) * c["dim"] + (c["dim"] + 1) * 2 * (b.horizon - a.horizon)
    if name.startswith("set_transformer"):
        return 5 * (b.t_obs - a.t_obs) * c["dim"] + (c["dim"] + 1) * 2 * (b.horizon - a.horizon)
    if name == "vectornet":  # the output layer, per mode; the head and scorer read every step
        h, modes = c["hidden"], 1 if c["mode_queries"] else 6
        extra_steps = 2 * (b.t_obs - a.t_obs) * h * (1 + c["score_endpoints"])
        return (h + 1) * modes * 2 * (b.horizon - a.horizon) + extra_steps
    return 0


@pytest.mark.parametrize("name", TORCH)
def test_inputs_and_heads_are_sized_by_the_task(name):
    a, b = fresh(name, AV1), fresh(name, AV2)
    assert (a.task, b.task) == (AV1, AV2)
    assert a.config["task"] == AV1.to_json() and b.config["task"] == AV2.to_json()
    assert b.n_parameters() - a.n_parameters() == _extra_weights(name, AV1, b.task)
    for model in (a, b):
        t = model.task
        inputs = model.example_inputs(3)
        assert inputs[0].shape[2] == t.t_obs  # steps (trajectory models) or vectors (VectorNet)
        with torch.inference_mode():
            traj, _ = model.module(*inputs)
        assert traj.shape == (1, model.modes, t.horizon, 2)
    custom = fresh(name, Task("obs7-h12", 7, 12))
    with torch.inference_mode():
        traj, _ = custom.module(*custom.example_inputs(2))
    assert traj.shape[2] == 12 and custom.example_inputs(2)[0].shape[2] == 7


@EACH_TASK
@pytest.mark.parametrize("name", TORCH)
def test_output_shapes_from_1_to_512_agents(name, task, maps):
    """The module's outputs and inputs at small scenes; 512 agents (the sweeps' largest) through
    `predict` beside a one-agent scene: encoded, padded to 512 and run in one batch, once."""
    model = fresh(name, task)
    k = model_info(name).modes
    for n in (1, 2, 17):
        inputs = model.example_inputs(n)
        with torch.inference_mode():
            traj, logits = model.module(*inputs)
        assert traj.shape == (1, k, task.horizon, 2) and traj.dtype == torch.float32
        assert logits.shape == (1, k)
        assert torch.isfinite(traj).all() and torch.isfinite(logits).all()
        scene = task_scene(task, n, seed=n, with_gaps=False)
        batch = model.encode([scene], maps_for(name, maps))
        no_map = reads_map_polylines(model)  # no map here: no lanes, no polylines
        like = model.example_inputs(n, n_polylines=0) if no_map else inputs
        assert [tuple(x.shape) for x in batch.inputs] == [tuple(x.shape) for x in like]
        assert [x.dtype for x in batch.inputs] == [x.dtype for x in inputs]
    scenes = [task_scene(task, 1, seed=1, scene_id="one"), task_scene(task, 512, seed=2)]
    pred = model.predict(scenes, maps_for(name, maps))
    assert pred.trajectories.shape == (2, k, task.horizon, 2)
    assert pred.probabilities.shape == (2, k)
    assert np.isfinite(pred.trajectories).all()
    np.testing.assert_allclose(pred.probabilities.sum(axis=1), 1.0, atol=1e-9)


@EACH_TASK
@pytest.mark.parametrize("name", TORCH)
def test_encode_gives_targets_and_frames(name, task, scenes_of, maps):
    model = fresh(name, task)
    scenes = scenes_of(task)[:3]
    h = task.horizon
    batch = model.encode(scenes, maps_for(name, maps))
    assert batch.target.shape == (3, h, 2) and batch.target.dtype == torch.float32
    assert batch.target_valid.shape == (3, h) and batch.target_valid.dtype == torch.bool
    assert batch.origin.shape == (3, 2) and batch.origin.dtype == np.float64
    assert batch.heading.shape == (3,) and batch.scene_ids == tuple(s.scene_id for s in scenes)
    s = scenes[0]
    truth = s.frame().to_local(s.xy_fut[s.focal, :h])
    np.testing.assert_allclose(batch.target[0].numpy(), truth, atol=1e-3)
    back = to_city(batch.target.double().numpy(), batch.origin, batch.heading)
    np.testing.assert_allclose(back[0], s.xy_fut[s.focal, :h], atol=1e-3)
    test_like = [dataclasses.replace(s, xy=s.xy_obs, valid=s.valid_obs) for s in scenes[:2]]
    assert model.encode(test_like, maps_for(name, maps)).target is None
    short = [cut(s, task.t_obs, h - 1) for s in scenes[:2]]  # one future step too few
    assert model.encode(short, maps_for(name, maps)).target is None


@EACH_TASK
@pytest.mark.parametrize("name", TORCH)
def test_reads_the_last_t_obs_steps_and_predicts_the_horizon(name, task, val, maps):
    """A scene with more history and future than the task's predicts exactly as the same scene
    cut to its last t_obs observed and first horizon future steps; the history before the window
    may be anything."""
    model = fresh(name, task)
    long = [
        task_scene(task, 4, extra_obs=13, extra_fut=7, near=v, seed=i, scene_id=f"long{i}")
        for i, v in enumerate(val[:3])
    ]
    short = [cut(s, task.t_obs, task.horizon) for s in long]
    for s in long:
        s.xy[:, :13] += 500.0  # before the window
    a = model.predict(long, maps_for(name, maps))
    b = model.predict(short, maps_for(name, maps))
    np.testing.assert_array_equal(a.trajectories, b.trajectories)
    np.testing.assert_array_equal(a.probabilities, b.probabilities)


@EACH_TASK
@pytest.mark.parametrize("name", TORCH)
def test_fewer_observed_steps_are_front_padded(name, task, val, maps):
    """A scene with fewer observed steps than the task reads is padded at the front with
    invalid steps (the documented behaviour): as if those steps had not been observed."""
    model = fresh(name, task)
    s = task_scene(task, 4, near=val[0], seed=3, scene_id="short")
    short = cut(s, task.t_obs - 6, task.horizon)
    padded = front_padded(short, 6)
    a = model.predict([short], maps_for(name, maps))
    b = model.predict([padded], maps_for(name, maps))
    np.testing.assert_array_equal(a.trajectories, b.trajectories)
    assert model.encode([short], maps_for(name, maps)).inputs[0].shape[2] == task.t_obs


@EACH_TASK
@pytest.mark.parametrize("name", TORCH)
def test_invariant_to_the_other_agents_order(name, task, scenes_of, maps):
    model = fresh(name, task)
    scene = scenes_of(task)[4]
    rng = np.random.default_rng(0)
    perm = rng.permutation(scene.n_agents)
    a = model.predict([scene], maps_for(name, maps))
    b = model.predict([permuted(scene, perm)], maps_for(name, maps))
    np.testing.assert_allclose(a.trajectories, b.trajectories, atol=1e-4)
    np.testing.assert_allclose(a.probabilities, b.probabilities, atol=1e-6)


@EACH_TASK
@pytest.mark.parametrize("name", TORCH)
def test_padding_changes_nothing(name, task, scenes_of, maps):
    model = fresh(name, task)
    scenes = scenes_of(task)
    small = min(scenes, key=lambda s: s.n_agents)
    big = max(scenes, key=lambda s: s.n_agents)
    alone = model.predict([small], maps_for(name, maps))
    padded = model.predict([big, small], maps_for(name, maps))
    np.testing.assert_allclose(padded.trajectories[1:], alone.trajectories, atol=1e-4)
    np.testing.assert_allclose(padded.probabilities[1:], alone.probabilities, atol=1e-6)
    one = task_scene(task, 1, scene_id="lonely")  # a single agent beside a crowded scene
    np.testing.assert_allclose(
        model.predict([big, one], maps_for(name, maps)).trajectories[1:],
        model.predict([one], maps_for(name, maps)).trajectories,
        atol=1e-4,
    )


def _swap_focal(inputs: tuple[torch.Tensor, ...], j: int) -> tuple[torch.Tensor, ...]:
    """The same inputs (same frame, same agents) with agent j made the focal one."""
    out = [x.clone() for x in inputs]
    order = torch.arange(inputs[0].shape[1])
    order[0], order[j] = j, 0
    for i, x in enumerate(out):
        if x.ndim >= 2 and x.shape[1] == inputs[0].shape[1]:
            out[i] = x[:, order]
    x = out[0]
    if x.shape[-1] == 6:  # traj: the focal channel
        x[..., 5] = 0.0
        x[:, 0, :, 5] = 1.0
    else:  # vectornet polylines: the focal one-hot, on real vectors only
        x[..., 5] = 0.0
        x[:, 0, :, 5] = out[1][:, 0].float()
    return tuple(out)


@EACH_TASK
@pytest.mark.parametrize("name", TORCH)
def test_the_focal_agent_is_identified(name, task):
    """Same frame and agents, another agent named focal: a model that pooled over the agents
    without knowing which one to predict would not change its output."""
    model = fresh(name, task)
    inputs = model.example_inputs(6)
    with torch.inference_mode():
        a, _ = model.module(*inputs)
        b, _ = model.module(*_swap_focal(inputs, 4))
    assert (a - b).abs().max() > 1e-3


@EACH_TASK
def test_bad_inputs_give_clear_errors(task, scenes_of):
    model = fresh("lstm_mhsa", task)
    s = scenes_of(task)[0]
    blind = s.valid.copy()
    blind[s.focal, : s.t_obs] = False
    bad = dataclasses.replace(s, valid=blind, scene_id="blind")
    with pytest.raises(MpbenchError, match="scene blind: the focal agent has no valid observed"):
        model.predict([bad])
    with pytest.raises(ValueError, match="at least one agent"):
        model.example_inputs(0)
    assert model.predict([]).trajectories.shape == (0, 1, task.horizon, 2)
    with pytest.raises(MpbenchError, match="bad option"):
        create_model("set_transformer", task=task, pretrained=False, no_such_option=1)


@pytest.mark.parametrize("name", TORCH[:1])
def test_to_cpu_keeps_predictions_bit_for_bit(name, val, maps):
    task = AV1
    model = fresh(name, task)
    before = model.predict(val[:3], maps_for(name, maps))
    assert model.device == torch.device("cpu")
    assert model.to("cpu") is model and model.device == torch.device("cpu")
    after = model.predict(val[:3], maps_for(name, maps))
    np.testing.assert_array_equal(before.trajectories, after.trajectories)
    np.testing.assert_array_equal(before.probabilities, after.probabilities)


@pytest.mark.parametrize("mode", ["eval", "train", "eval-skipping"])
@pytest.mark.parametrize("name", TORCH)
def test_a_padded_batch_gives_each_scene_what_it_gives_alone(name, mode):
    """In training and in `mpbench train`'s validation (`blocks.skipping_padding`), models may
    skip a batch's padding (`blocks.per_real_row`: VectorNet's subgraph, the LSTM encoder): in
    every mode each scene of a padded batch gives what it gives alone, and the padding gets no
    gradient."""
    from mpbench.models.blocks import skipping_padding
    from mpbench.train.data import collate

    model = fresh(name)
    net = model.module.train(mode == "train")
    if mode == "train" and any(
        isinstance(m, torch.nn.modules.batchnorm._BatchNorm) for m in net.modules()
    ):
        pytest.skip("batch norm in training mode couples a batch's scenes by design")
    alone = [model.example_inputs(a) for a in (1, 4, 2)]
    batch = collate(alone)
    batch[0].requires_grad_(True)
    with skipping_padding() if mode == "eval-skipping" else contextlib.nullcontext():
        traj, logits = net(*batch)
        for i, one in enumerate(alone):
            t1, l1 = net(*one)
            torch.testing.assert_close(traj[i : i + 1], t1, atol=1e-5, rtol=1e-5)
            torch.testing.assert_close(logits[i : i + 1], l1, atol=1e-5, rtol=1e-5)
    (traj.sum() + logits.sum()).backward()
    if batch[0].grad is None:  # rasterised in the module: no gradient reaches the tracks
        return
    grad = batch[0].grad.abs().flatten(2).sum(-1)  # per agent (or polyline)
    padded = batch[0].detach().abs().flatten(2).sum(-1) == 0
    assert (grad[padded] == 0).all() and (grad[~padded] > 0).any()
