"""The model itself, in this process: registered by its entry point, shaped by its task
(Argoverse 1 and 2), a scene predicted the same alone or padded in a batch, a checkpoint that
rebuilds it."""

from __future__ import annotations

from importlib import metadata

import numpy as np
import pytest

pytest.importorskip(
    "mpbench_gru", reason="the example plug-in is not installed: pip install -e examples/plugin"
)

import torch
from mpbench_gru.model import MODES, GruMlp

from mpbench.core.task import AV1, AV2
from mpbench.data.bulk import LoadOptions
from mpbench.data.sources import load_source
from mpbench.models.registry import create_model, list_models, model_info

#: A few synthetic scenes, generated at the task's length.
DATA = "synthetic:scenes=12,seed=5"


def scenes_for(task, cache_dir):
    options = LoadOptions(task=task, cache_dir=cache_dir, progress=False)
    return load_source(DATA, "all", options).scenes


def fresh(task):
    """The model for `task` with its seeded random weights (no RandomWeightsWarning)."""
    return create_model("gru_mlp", task=task, pretrained=False)


def test_registered_by_its_entry_point():
    points = {ep.name: ep.value for ep in metadata.entry_points(group="mpbench.models")}
    assert points.get("gru_mlp") == "mpbench_gru.model"
    assert "gru_mlp" in list_models(family="user")
    info = model_info("gru_mlp")
    assert (info.modes, info.input_kind, info.module) == (MODES, "Traj.", "mpbench_gru.model")


@pytest.mark.parametrize("task", [AV1, AV2], ids=["av1", "av2"])
def test_shapes_follow_the_task(task, cache_dir):
    model = fresh(task)
    assert isinstance(model, GruMlp) and model.task == task
    traj, mask = model.example_inputs(7)
    assert traj.shape == (1, 7, task.t_obs, 6) and mask.shape == (1, 7) and mask.dtype == torch.bool
    with torch.inference_mode():
        out, logits = model.module(traj, mask)
    assert out.shape == (1, MODES, task.horizon, 2) and logits.shape == (1, MODES)
    scenes = scenes_for(task, cache_dir)
    p = model.predict(scenes)
    assert p.trajectories.shape == (len(scenes), MODES, task.horizon, 2)
    assert np.isfinite(p.trajectories).all()
    np.testing.assert_allclose(p.probabilities.sum(axis=1), 1.0, rtol=1e-12)


def test_a_scene_alone_or_padded_in_a_batch(cache_dir):
    """Padding agents weigh nothing: each scene of a batch (padded to its largest scene) gets
    what it gets alone."""
    scenes = scenes_for(AV1, cache_dir)
    sizes = [s.n_agents for s in scenes]
    assert len(set(sizes)) > 1, sizes  # else nothing is padded
    model = fresh(AV1)
    together = model.predict(scenes)
    for i, scene in enumerate(scenes):
        alone = model.predict([scene])
        np.testing.assert_allclose(alone.trajectories[0], together.trajectories[i], atol=1e-4)
        np.testing.assert_allclose(alone.probabilities[0], together.probabilities[i], atol=1e-6)


def test_checkpoint_rebuilds_the_model(tmp_path):
    """A checkpoint records the config and the task: it rebuilds the same model, refuses the
    other task."""
    from mpbench.core.errors import MpbenchError

    model = fresh(AV2)
    with torch.no_grad():
        model.module.decoder[0].bias.add_(0.5)  # weights no fresh model has
    path = model.save_checkpoint(tmp_path / "gru_mlp.pt")
    back = create_model("gru_mlp", task=AV2, checkpoint=path)
    inputs = model.example_inputs(5)
    with torch.inference_mode():
        for a, b in zip(model.module(*inputs), back.module(*inputs), strict=True):
            assert torch.equal(a, b)
    assert back.weights["source"] == "checkpoint"
    with pytest.raises(MpbenchError, match="a checkpoint for task av2"):
        create_model("gru_mlp", task=AV1, checkpoint=path)
