"""Inputs for the latency profilers: batches, agent axes, random padded inputs, N-agent scenes."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
import torch

from mpbench.core.errors import MpbenchError
from mpbench.core.task import AV1, AV2
from mpbench.data.bulk import LoadOptions
from mpbench.models.base import RandomWeightsWarning
from mpbench.models.registry import create_model
from mpbench.profile.inputs import agent_axes, batched, randomised, scenes_of
from tests.models.helpers import EACH_TASK

AXES = {
    "lstm_mhsa": ((1,), (1,)),
    "lstm_mhsa_goals": ((1,), (1,), ()),
    "set_transformer": ((1,), (1,)),
    "set_transformer_goals": ((1,), (1,), ()),
    "vectornet": ((1,), (1,), (1,)),
}


def _model(name, task=AV1):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RandomWeightsWarning)
        return create_model(name, task=task)


def test_batched_repeats_the_scene():
    x = (torch.arange(6.0).reshape(1, 2, 3), torch.tensor([[True, False]]))
    b = batched(x, 4)
    assert [t.shape for t in b] == [(4, 2, 3), (4, 2)]
    assert b[1].dtype == torch.bool
    for t, orig in zip(b, x, strict=True):
        assert torch.equal(t, orig.expand_as(t))
        assert t.is_contiguous()
    with pytest.raises(ValueError):
        batched((torch.zeros(2, 3),), 4)
    with pytest.raises(ValueError):
        batched(x, 0)


@EACH_TASK
@pytest.mark.parametrize("name", sorted(AXES))
def test_agent_axes_of_the_torch_models(name, task):
    assert agent_axes(_model(name, task)) == AXES[name]


def test_agent_axes_refuse_inputs_that_ignore_the_agents():
    class Fixed:
        name = "fixed"

        def example_inputs(self, n_agents):
            return (torch.zeros(1, 4),)

    with pytest.raises(MpbenchError, match="model fixed: no input"):
        agent_axes(Fixed())


def test_randomised_keeps_shapes_and_pads_masks():
    model = _model("vectornet")
    x = model.example_inputs(40)
    axes = agent_axes(model)
    r = randomised(x, axes, seed=1)
    for a, b in zip(x, r, strict=True):
        assert a.shape == b.shape and a.dtype == b.dtype
    assert not torch.equal(r[0], x[0])
    p = x[2].shape[1]
    pad = int(p * 0.25)
    assert not r[2][0, p - pad :].any() and not r[1][0, p - pad :].any()
    assert torch.equal(r[2][0, : p - pad], x[2][0, : p - pad])
    assert all(torch.equal(a, b) for a, b in zip(r, randomised(x, axes, seed=1), strict=True))
    channel_std = x[0].reshape(-1, 9).std(0)
    assert torch.all((r[0] - x[0]).reshape(-1, 9).std(0) <= 2 * channel_std + 1e-6)


def test_randomised_keeps_the_only_agent():
    model = _model("lstm_mhsa")
    r = randomised(model.example_inputs(1), agent_axes(model), seed=0)
    assert r[1].all()


def test_scenes_of_exactly_n_agents(tmp_path):
    opts = LoadOptions(cache_dir=tmp_path, progress=False)
    scenes = scenes_of(7, 3, seed=2, options=opts)
    assert len(scenes) == 3
    assert all(s.n_agents == 7 for s in scenes)
    again = scenes_of(7, 3, seed=2, options=opts)
    assert [s.scene_id for s in again] == [s.scene_id for s in scenes]
    assert np.array_equal(again[0].xy, scenes[0].xy, equal_nan=True)


def test_scenes_of_a_task(monkeypatch):
    """The scenes are generated for the task asked (`LoadOptions.task`), the caller's other
    options kept; without one, for the options' own task."""
    from mpbench.data import sources

    seen = []
    real = sources.load_source

    def spy(spec, split, options):
        seen.append(options)
        return real(spec, split, dataclasses.replace(options, task=None, cache=False))

    monkeypatch.setattr(sources, "load_source", spy)
    opts = LoadOptions(progress=False, workers=1)
    assert len(scenes_of(3, 2, options=opts, task=AV2)) == 2
    assert len(scenes_of(3, 2, options=dataclasses.replace(opts, task=AV1))) == 2
    assert [o.task for o in seen] == [AV2, AV1]
    assert all(o.workers == 1 for o in seen)
