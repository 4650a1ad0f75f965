"""Every built-in runtime on one tiny torch model: outputs against torch eager (exact runtimes
within the parity tolerance, int8 ones finite and close), `bind` for timing, and what each
records of its preparation. torch-compile is compiled once, here only."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from mpbench.profile.runtimes import get_runtime, list_runtimes, prepare_runtime
from mpbench.profile.settings import PARITY_AGENTS, PARITY_TOLERANCE
from tests.profile.runtimes.tiny import TinyModel

#: Largest |int8 - eager| accepted of the tiny model, metres (its outputs are metres too).
INT8_CLOSE_M = 0.5


@pytest.fixture(scope="module")
def model():
    return TinyModel()


@pytest.fixture(scope="module", params=list_runtimes())
def engine(request, model, tmp_path_factory):
    return prepare_runtime(request.param, model, tmp_path_factory.mktemp("rt"), threads=(1, 2))


def _eager(model, inputs):
    with torch.inference_mode():
        return model.module(*inputs)


@pytest.mark.parametrize("n_agents", [1, 5, 23])
def test_outputs_against_eager(engine, model, n_agents):
    inputs = model.example_inputs(n_agents)
    traj, logits = engine(*inputs)
    ref_traj, ref_logits = _eager(model, inputs)
    assert isinstance(traj, torch.Tensor) and traj.device.type == "cpu"
    assert traj.shape == ref_traj.shape and logits.shape == ref_logits.shape
    assert torch.isfinite(traj).all() and torch.isfinite(logits).all()
    diff = float((traj - ref_traj).abs().max())
    if engine.exact:
        assert diff < PARITY_TOLERANCE
    else:
        assert diff < INT8_CLOSE_M


def test_bind_gives_a_call_at_each_thread_count(engine, model):
    inputs = model.example_inputs(7)
    ref, _ = _eager(model, inputs)
    for threads in (1, 2):
        out = engine.bind(inputs, threads)()
        traj = torch.as_tensor(np.asarray(out[0]))
        assert traj.shape == ref.shape
    memory = engine.memory(inputs)
    assert memory is None or memory() is not None


def test_engine_reports_its_preparation(engine):
    spec = get_runtime(engine.runtime)
    assert engine.exact == spec.exact and engine.prepare_s >= 0
    details = json.loads(json.dumps(engine.details))  # JSON-able
    checked = details.get("parity") or details.get("vs_eager")
    if engine.runtime != "torch-eager":
        assert [p["n_agents"] for p in checked["points"]] == list(PARITY_AGENTS)
    if engine.runtime == "torch-compile":
        first = details["first_call_s"]
        assert len(first) >= len(PARITY_AGENTS) and engine.prepare_s > 0
        assert [k.split(":")[0] for k in details["compile_shapes"]] == ["1 threads", "2 threads"]
        after = sum(v for k, v in first.items() if k not in details["compile_shapes"])
        assert details["recompile_s"] == pytest.approx(after)
        assert not engine.fell_back(1) and not engine.fell_back(2)
        assert json.loads(json.dumps(engine.account()))["skipped_at"] is None
    if engine.runtime == "onnxruntime-int8":
        assert details["quantisation"]["weight_type"] == "QInt8"
        assert details["export"]["n_agents_export"] > 0
    if engine.runtime == "torch-int8":
        assert details["quantised_layers"] == 3
        assert any("deprecated" in w for w in details["warnings"])


def test_int8_runtimes_change_the_outputs(engine, model):
    if engine.exact:
        pytest.skip("exact runtime")
    inputs = model.example_inputs(9)
    assert not torch.equal(engine(*inputs)[0], _eager(model, inputs)[0])
