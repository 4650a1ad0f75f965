"""`--onnx-shapes static`: a module whose export with dynamic axes fails (a per-scene Python loop)
gets a one-line error naming the construct and the static option, and, exported static, one
graph per agent count (and per other shape met), each checked against torch eager, timed on
ONNX Runtime, with the tables saying the shapes were static."""

from __future__ import annotations

import pytest
import torch

from mpbench.core.errors import MpbenchError
from mpbench.data.bulk import LoadOptions
from mpbench.profile.inputs import batched
from mpbench.profile.onnx import export_failure, export_onnx
from mpbench.profile.runtimes import prepare_runtime
from mpbench.profile.runtimes.ort_static import STATIC_NOTE, shape_key
from mpbench.profile.settings import CostSettings, ExportShapes
from mpbench.report.cost_tables import efficiency_table, latency_table, latency_terms_table
from mpbench.report.runtime_table import runtimes_table
from mpbench.run.cost import latency as latency_suite
from mpbench.run.suites import run_suites
from tests.profile.runtimes.tiny import TinyModel, TinyNet
from tests.registry_util import temp_model

#: torch's text when a tensor made in forward lands in the exported program's constants
#: (torch/export/_trace.py, `error_on_lifted_constant_tensors`).
FAKE_CONSTANT = (
    "We found a fake tensor in the exported program constant's list. This typically means our "
    "tracing system encountered an op that we can't trace through. For the potential source, "
    "you can refer to following model attribute: lifted_tensor_0. Please file an issue on github."
)


class LoopNet(TinyNet):
    """TinyNet one scene at a time: a per-scene Python loop over the batch axis."""

    def forward(self, traj, agent_mask):
        outs = []
        for b in range(len(traj)):
            outs.append(super().forward(traj[b : b + 1], agent_mask[b : b + 1]))
        return torch.cat([o[0] for o in outs]), torch.cat([o[1] for o in outs])


class TinyLoop(TinyModel):
    name = "tiny_loop"

    def build(self):
        return LoopNet(self.modes, self.task.horizon)


def test_dynamic_export_of_a_per_scene_loop_says_what_to_change(tmp_path):
    with pytest.raises(MpbenchError) as e:
        export_onnx(TinyLoop(), tmp_path / "loop.onnx", dynamic_batch=True)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("model tiny_loop: ONNX export")
    assert "axis 0 of input 'traj', mpbench's dynamic batch axis" in msg
    assert "fixed at 2 in tracing: a per-scene Python loop" in msg
    assert msg.endswith("or use --onnx-shapes static")


def test_fake_constant_is_named_as_a_tensor_made_from_python_data():
    said = export_failure(RuntimeError(FAKE_CONSTANT), dynamic_batch=True)
    assert said.startswith("a fake tensor in the exported program's constants")
    assert "torch.tensor(...)/a per-scene loop" in said
    assert export_failure(ValueError("something else"), False) == "ValueError: something else"
    fixed = ValueError(
        "but tracing inferred a static shape of 16 for dimension inputs['traj'].shape[1]."
    )
    assert export_failure(fixed, True).startswith("tracing fixed axis 1 of input 'traj' at 16")


def test_static_int8_graph_per_shape_met(tmp_path):
    """The MODEL@RUNTIME path: no count given, a batch run scene by scene, a graph for each
    agent count met."""
    model = TinyLoop()
    engine = prepare_runtime(
        "onnxruntime-int8", model, tmp_path, threads=(1,), shapes=ExportShapes("static")
    )
    assert engine.graphs == {} and engine.details["onnx_shapes"] == "static"
    inputs = batched(model.example_inputs(3), 2)
    traj, logits = engine(*inputs)
    assert traj.shape == (2, 2, model.task.horizon, 2) and logits.shape == (2, 2)
    (graph,) = engine.details["graphs"].values()
    assert graph["export"]["shapes"] == "static" and graph["quantisation"]["quantised_nodes"]
    assert graph["parity"]["n_agents"] == 3  # the two scenes ran one at a time: one graph
    assert list(engine.graphs) == [shape_key(model.example_inputs(3))]
    again = engine(*model.example_inputs(3))[0]
    torch.testing.assert_close(traj[:1], again)


@pytest.fixture(scope="module")
def static_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("static")
    cost = CostSettings(
        agent_counts=(1, 4),
        table_agents=4,
        quick=True,
        runtimes=("torch-eager", "onnxruntime"),
        onnx_shapes="static",
    )
    opts = LoadOptions(cache_dir=out / "cache", progress=False)
    with temp_model("tiny_loop", TinyLoop, modes=2), pytest.MonkeyPatch.context() as mp:
        # a throughput batch of 2: the loop's graph at 64 scenes unrolls 64 times (slow)
        mp.setattr(latency_suite, "THROUGHPUT_BATCH", 2)
        yield run_suites(
            ["tiny_loop"], ("latency",), data="synthetic:scenes=20", out=out,
            load_options=opts, cost=cost,
        )  # fmt: skip


def test_static_graphs_per_agent_count_timed_and_checked(static_run):
    ort = static_run.details["latency"]["tiny_loop"]["runtimes"]["onnxruntime"]
    assert ort["onnx_shapes"] == "static" and "error" not in ort
    keys = list(ort["graphs"])
    assert keys[:2] == ["1x1x20x6 1x1", "1x4x20x6 1x4"]  # the sweep's, when prepared
    assert keys[2:] == ["2x4x20x6 2x4"]  # the throughput batch's, when first bound
    assert ort["later_prepare_s"] > 0
    assert {p["n_agents"] for p in ort["parity"]["points"]} == {1, 4}
    timed = {
        r.n_agents
        for r in static_run.records
        if r.runtime == "onnxruntime" and r.metric == "latency_p50_ms" and r.threads == 1
    }
    assert timed == {1, 4}
    assert any(
        r.metric == "throughput_sps" and r.runtime == "onnxruntime" for r in static_run.records
    )


def test_tables_say_static_shapes_and_too_few_points(static_run):
    table = latency_table(static_run)
    assert any(n.startswith(STATIC_NOTE) and "onnxruntime of tiny_loop" in n for n in table.notes)
    assert "N = 1, 4" in table.caption
    terms = latency_terms_table(static_run)
    assert any("tiny_loop: not fitted, timed at N = 1, 4 only" in n for n in terms.notes)
    for other in (efficiency_table(static_run), runtimes_table(static_run)):
        assert any(n.startswith(STATIC_NOTE) for n in other.notes)
