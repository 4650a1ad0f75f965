"""Every registered model keeps the contract (`mpbench.core.contract`) at both built-in tasks:
fitted on a few synthetic train scenes, it predicts K = `modes` finite city-frame trajectories of
the task's horizon per val scene, with probabilities, deterministically; torch models expose the
module that predicts, its example inputs of the task's window.

Argoverse 1's task runs on the synthetic source; Argoverse 2's on scenes of its length built in
code on the synthetic world's map, around the synthetic scenes' focal agents."""

from __future__ import annotations

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from mpbench.core.contract import Predictor, TorchPredictor
from mpbench.core.task import AV1
from mpbench.data.bulk import LoadOptions
from mpbench.data.sources import load_source
from mpbench.maps.provider import open_maps
from mpbench.models.registry import model_info
from tests.models.helpers import EACH_TASK, task_scene
from tests.registry_util import create_for_test, shipped_models

SOURCE = "synthetic:scenes=80,seed=3"  #: 64 train, 8 val scenes
#: Val scenes predicted (the first of the 8; AV2's copies have 4 to 7 agents): one padded batch
#: of scenes of several sizes, as 8 were, at half the cost of the three predicts of each model.
VAL_SCENES = 4
NEAR_M = 300.0  #: predictions stay this close to the focal agent's last observed position

MODELS = shipped_models()


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """scikit-learn spreads its small neighbour searches over OpenMP threads, which crawl when
    another process keeps the cores busy (8x slower here): one thread keeps the tests fast."""
    with threadpool_limits(1):
        yield


@pytest.fixture(scope="module")
def synthetic():
    opts = LoadOptions(cache=False, progress=False)
    val = load_source(SOURCE, "val", opts).scenes[:VAL_SCENES]
    return load_source(SOURCE, "train", opts).scenes, val


@pytest.fixture(scope="module")
def data_of(synthetic):
    """`data_of(task)`: (train, val) scenes of the task's length."""
    made = {AV1.name: synthetic}

    def get(task):
        if task.name not in made:
            made[task.name] = tuple(
                [
                    task_scene(task, 4 + i % 6, near=s, seed=i, scene_id=f"{part}{i}")
                    for i, s in enumerate(scenes)
                ]
                for part, scenes in zip(("train", "val"), synthetic, strict=True)
            )
        return made[task.name]

    return get


def _fit_predict(name, task, data):
    info = model_info(name)
    maps = open_maps("auto") if info.needs_map else None
    train, val = data
    model = create_for_test(name, short_rollout=False, task=task)
    if hasattr(model, "fit"):
        model.fit(train, maps)
    return model, model.predict(val, maps), maps


@pytest.fixture(scope="module")
def fitted(data_of):
    """`fitted(name, task)`: the model for the task, fitted, and its val predictions."""
    cache = {}

    def get(name, task):
        if (name, task.name) not in cache:
            cache[name, task.name] = _fit_predict(name, task, data_of(task))
        return cache[name, task.name]

    return get


def test_the_registry_has_the_baselines():
    assert {"constant_velocity", "nearest_neighbour", "nearest_neighbour_map"} <= set(MODELS)


@EACH_TASK
@pytest.mark.parametrize("name", MODELS)
def test_prediction_keeps_the_contract(name, task, data_of, fitted):
    model, pred, _ = fitted(name, task)
    _, val = data_of(task)
    info = model_info(name)
    assert isinstance(model, Predictor)
    assert model.modes == info.modes and model.task == task
    s, k = len(val), info.modes
    assert pred.trajectories.shape == (s, k, task.horizon, 2)
    assert pred.trajectories.dtype == np.float64 and pred.probabilities.dtype == np.float64
    assert np.isfinite(pred.trajectories).all() and np.isfinite(pred.probabilities).all()
    assert (pred.probabilities >= 0).all()
    np.testing.assert_allclose(pred.probabilities.sum(axis=1), 1.0, atol=1e-6)
    assert pred.scene_ids == tuple(sc.scene_id for sc in val)
    last = np.stack([sc.frame().origin for sc in val])
    dist = np.linalg.norm(pred.trajectories - last[:, None, None], axis=-1)
    assert dist.max() < NEAR_M, f"a prediction {dist.max():.0f} m from its agent"


@EACH_TASK
@pytest.mark.parametrize("name", MODELS)
def test_prediction_is_deterministic(name, task, data_of, fitted):
    model, pred, maps = fitted(name, task)
    _, val = data_of(task)
    again = model.predict(val, maps)
    np.testing.assert_array_equal(again.trajectories, pred.trajectories)
    np.testing.assert_array_equal(again.probabilities, pred.probabilities)
    _, fresh, _ = _fit_predict(name, task, data_of(task))  # a new instance, fitted again
    np.testing.assert_array_equal(fresh.trajectories, pred.trajectories)
    np.testing.assert_array_equal(fresh.probabilities, pred.probabilities)


@EACH_TASK
@pytest.mark.parametrize("name", MODELS)
def test_torch_models_expose_their_module(name, task, fitted):
    model, _, _ = fitted(name, task)
    if not hasattr(model, "module"):
        pytest.skip(f"{name} is not a torch model")
    import torch

    assert isinstance(model, TorchPredictor)
    assert isinstance(model.module, torch.nn.Module)
    for n in (1, 4, 17):
        inputs = model.example_inputs(n)
        assert isinstance(inputs, tuple) and inputs
        assert all(isinstance(x, torch.Tensor) for x in inputs)
        assert inputs[0].shape[2] == task.t_obs  # the window: steps, or VectorNet's vectors
        with torch.inference_mode():
            traj, logits = model.module(*inputs)
        assert traj.shape == (1, model.modes, task.horizon, 2)
        assert logits.shape == (1, model.modes)
