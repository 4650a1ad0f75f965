"""Parameter summaries: torch modules, the nearest-neighbour banks, models with neither."""

from __future__ import annotations

import warnings

import pytest

from mpbench.models.registry import create_model
from mpbench.profile.params import ParamSummary, parameter_summary
from tests.scenes import make_scene


def _model(name: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return create_model(name)


@pytest.mark.parametrize("name", ["lstm_mhsa", "set_transformer_goals", "vectornet"])
def test_torch_models_count_their_module(name):
    m = _model(name)
    s = parameter_summary(m)
    assert s.total == sum(p.numel() for p in m.module.parameters()) > 0
    assert s.trainable == s.total
    assert s.buffers == sum(b.numel() for b in m.module.buffers())
    assert s.stored_values is None and f"{s.total:,}" in s.note


def test_constant_velocity_has_no_parameters():
    assert parameter_summary(_model("constant_velocity")) == ParamSummary(0, 0, 0, "no parameters")


@pytest.mark.parametrize("name", ["nearest_neighbour", "nearest_neighbour_map"])
def test_nearest_neighbour_reports_its_bank_apart(name):
    m = _model(name)
    before = parameter_summary(m)
    assert before.total == 0 and before.stored_values is None and "not fitted" in before.note
    scenes = [make_scene(3, seed=i, scene_id=f"s{i}") for i in range(24)]
    m.fit(scenes)
    s = parameter_summary(m)
    bank = m.bank_summary()
    assert s.total == s.trainable == 0
    assert s.stored_values == bank["trajectories"] * (38 + 60)  # 19 step deltas, 30 offsets
    assert s.stored_bytes == bank["bytes"] == 8 * s.stored_values
    assert f"{bank['trajectories']:,} training trajectories" in s.note
