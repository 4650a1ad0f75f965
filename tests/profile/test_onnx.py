"""ONNX export of every torch model with a dynamic agent axis, and parity with torch eager.

Each model is exported once per session (`onnx_exports`, tests/conftest.py), the slow part of
these tests."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from mpbench.core.contract import TorchPredictor
from mpbench.core.errors import MpbenchError
from mpbench.models.base import RandomWeightsWarning
from mpbench.profile.inputs import batched
from mpbench.profile.onnx import ExportInfo, OrtSession, check_parity, export_onnx
from mpbench.profile.settings import EXPORT_AGENTS, PARITY_AGENTS, PARITY_TOLERANCE
from tests.registry_util import ORT_NOT_EXACT, create_for_test, shipped_models


def _model(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RandomWeightsWarning)
        return create_for_test(name)


TORCH_MODELS = [n for n in shipped_models() if isinstance(_model(n), TorchPredictor)]


def _eager(model, inputs):
    with torch.inference_mode():
        return [t.numpy() for t in model.module.eval()(*inputs)]


@pytest.fixture(scope="module", params=TORCH_MODELS)
def exported(request, onnx_exports):
    """(model, export info, one-thread session, eager outputs at 5 agents before the export),
    from the session's one export per model (tests/conftest.py; the benchmarks reuse it)."""
    e = onnx_exports(request.param)
    return e.model, e.info, e.session, e.before


def test_every_torch_model_is_covered():
    assert {"lstm_mhsa", "set_transformer", "vectornet"} <= set(TORCH_MODELS)


def test_export_keeps_the_agent_axes_symbolic(exported):
    model, info, _, _ = exported
    assert isinstance(info, ExportInfo) and Path(info.path).stat().st_size == info.size_bytes
    assert info.model == model.name and info.n_agents_export == EXPORT_AGENTS
    assert any(info.dynamic_axes)
    for shape, axes in zip(info.input_shapes, info.dynamic_axes, strict=True):
        for a in axes:
            assert not shape[a].isdigit(), info.input_shapes
    fixed = [
        d
        for s, ax in zip(info.input_shapes, info.dynamic_axes, strict=True)
        for i, d in enumerate(s)
        if i not in ax
    ]
    assert all(d.isdigit() for d in fixed)
    assert info.opset >= 18 and info.export_s > 0


def test_export_leaves_the_module_as_it_was(exported):
    model, _, _, before = exported
    after = _eager(model, model.example_inputs(5))
    for a, b in zip(before, after, strict=True):
        np.testing.assert_array_equal(a, b)


def test_parity_at_other_agent_counts(exported):
    model, info, session, _ = exported
    counts = [n for n in PARITY_AGENTS if n != info.n_agents_export]
    assert len(counts) >= 3
    result = check_parity(model, session, counts)
    assert [p.n_agents for p in result.points] == counts
    if model.name in ORT_NOT_EXACT and not result.ok(PARITY_TOLERANCE):
        pytest.xfail(ORT_NOT_EXACT[model.name])
    assert result.ok(PARITY_TOLERANCE), result
    assert result.max_scaled < 1e-4 and all(p.traj_scale_m >= 1.0 for p in result.points)


def test_parity_is_relative_to_the_outputs_scale_above_1():
    """float32 steps are 2.4e-4 m apart at 2 km: a difference of 2 steps there passes, the same
    difference on outputs under 1 m does not."""
    from mpbench.profile.onnx import ParityPoint, ParityResult

    far = ParityResult("m", (ParityPoint(200, 4.9e-4, 1e-6, traj_scale_m=2102.6),))
    near = ParityResult("m", (ParityPoint(200, 4.9e-4, 1e-6),))
    assert far.ok(1e-4) and not near.ok(1e-4)
    assert far.max_abs["trajectories_m"] == 4.9e-4  # the absolute difference is still reported


@pytest.mark.parametrize("n_agents", [1, 512])
def test_session_accepts_1_to_512_agents(exported, n_agents):
    model, _, session, _ = exported
    traj, logits = session(model.example_inputs(n_agents))
    assert traj.shape == (1, model.modes, model.task.horizon, 2)
    assert logits.shape == (1, model.modes)
    assert np.isfinite(traj).all()


def test_feeds_keep_dtypes_and_check_the_count(exported):
    model, _, session, _ = exported
    x = model.example_inputs(3)
    feeds = session.feeds(x)
    assert [f.dtype for f in feeds.values()] == [t.numpy().dtype for t in x]
    assert any(f.dtype == np.bool_ for f in feeds.values())
    assert np.array_equal(session.bind(x)()[0], session(x)[0])
    with pytest.raises(MpbenchError, match="inputs given"):
        session.feeds(x[:1])


def test_dynamic_batch_export(tmp_path):
    model = _model("set_transformer")
    info = export_onnx(model, tmp_path / "b.onnx", dynamic_batch=True)
    assert all(0 in ax for ax in info.dynamic_axes)
    session = OrtSession(info.path)
    for batch, n in ((1, 3), (5, 40)):
        x = batched(model.example_inputs(n), batch)
        for a, b in zip(session(x), _eager(model, x), strict=True):
            assert a.shape[0] == batch
            assert np.abs(a - b).max() < PARITY_TOLERANCE


class _Broken:
    """A model whose module cannot be exported, as `build` would make it."""

    name = "broken"
    modes = 1

    def __init__(self, forward):
        self.module = type("M", (torch.nn.Module,), {"forward": forward})()

    def example_inputs(self, n_agents):
        return (torch.zeros(1, n_agents, 8), torch.ones(1, n_agents, dtype=torch.bool))


def _raises(self, x, mask):
    raise RuntimeError("boom\nwith a long story")


def _fixed_agents(self, x, mask):
    return x.reshape(1, EXPORT_AGENTS * 8).sum(-1)  # only valid at the export size


@pytest.mark.parametrize(
    ("forward", "reason"),
    [
        (_raises, ": RuntimeError: boom;"),
        (_fixed_agents, ": tracing fixed axis 1 of input 'x' at 16"),
    ],
    ids=["raises", "fixed-agents"],
)
def test_export_errors_are_one_line(tmp_path, forward, reason):
    """One line naming the model, what to change and the static-shape option."""
    with pytest.raises(MpbenchError) as e:
        export_onnx(_Broken(forward), tmp_path / "x.onnx")
    assert str(e.value).startswith("model broken: ONNX export (dynamic agent axes) failed: ")
    assert reason in str(e.value) and str(e.value).endswith("or use --onnx-shapes static")
    assert "\n" not in str(e.value)


def test_ort_providers_cpu_cuda_and_a_missing_cuda(monkeypatch):
    import onnxruntime as ort

    from mpbench.profile.onnx import ort_providers

    assert ort_providers("cpu") == ["CPUExecutionProvider"]
    have = ["CUDAExecutionProvider", "CPUExecutionProvider"]
    monkeypatch.setattr(ort, "get_available_providers", lambda: have)
    assert ort_providers("cuda:1") == [("CUDAExecutionProvider", {"device_id": 1}), have[1]]
    monkeypatch.setattr(ort, "get_available_providers", lambda: ["CPUExecutionProvider"])
    with pytest.raises(MpbenchError, match="has no CUDAExecutionProvider") as e:
        ort_providers("cuda")
    assert "\n" not in str(e.value)
