"""The latency suite on user models: a torch model the ONNX exporter cannot take is still timed on
the other runtimes and predict, and the run says why its ONNX rows are missing, per runtime; a
model with nothing to quantise lacks torch-int8 rows only; every number lands in records of the
right runtime, threads and agent count. torch-compile is left out (its compile costs tens of
seconds; tests/profile/runtimes compiles one model)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from baselines.constant_velocity import ConstantVelocity
from mpbench.core.env import usable_cores
from mpbench.core.task import AV1
from mpbench.data.bulk import LoadOptions
from mpbench.profile.settings import THROUGHPUT_BATCH, CostSettings
from mpbench.run.cost import latency as latency_suite
from mpbench.run.suites import run_suites
from tests.profile.runtimes.tiny import NoLinear, TinyModel
from tests.registry_util import temp_model

DATA = "synthetic:scenes=30,seed=9"
RUNTIMES = ("torch-eager", "onnxruntime", "onnxruntime-int8", "torch-int8")
COST = CostSettings(agent_counts=(1, 4, 16, 64), table_agents=4, quick=True, runtimes=RUNTIMES)
MODELS = ["unexportable", "tiny", "no_linear"]


class DataDependent(nn.Module):
    """Control flow on a tensor's value: runs eagerly, cannot be exported."""

    def __init__(self):
        super().__init__()
        self.out = nn.Linear(2, AV1.horizon * 2)

    def forward(self, xy):
        h = xy.mean(dim=(1, 2))
        if float(h.sum()) > 1e9:  # data-dependent: torch.export refuses it
            h = -h
        return self.out(h).reshape(-1, 1, AV1.horizon, 2), torch.zeros(xy.shape[0], 1)


class Unexportable(ConstantVelocity):
    """Constant velocity for `predict`, and a small torch module for the cost suites."""

    def __init__(self):
        super().__init__()
        self.module = DataDependent().eval()

    def example_inputs(self, n_agents: int):
        return (torch.rand(1, n_agents, 20, 2, generator=torch.Generator().manual_seed(0)),)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("latency")
    opts = LoadOptions(cache_dir=out / "cache", progress=False)
    with (
        temp_model("unexportable", Unexportable),
        temp_model("tiny", TinyModel, modes=2),
        temp_model("no_linear", NoLinear),
    ):
        # A per-call budget no module here exceeds: the throughput batch is THROUGHPUT_BATCH
        # however loaded the machine is (`throughput_batch`'s own rule is tested below).
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(latency_suite, "THROUGHPUT_CALL_S", 1e6)
            done = run_suites(
                MODELS, ("latency",), data=DATA, out=out, load_options=opts, cost=COST
            )
        yield done


def _timed(run, model) -> set:
    return {
        (r.runtime, r.threads)
        for r in run.records
        if r.model == model and r.metric == "latency_p50_ms"
    }


def test_unexportable_model_is_timed_without_onnx(run):
    errors = {e.message.split()[0]: e for e in run.errors if e.model == "unexportable"}
    assert set(errors) == {"onnxruntime", "onnxruntime-int8"}
    for runtime, error in errors.items():
        assert error.kind == "latency" and error.message.startswith(f"{runtime} not timed:")
        assert "\n" not in error.message
        found = run.details["latency"]["unexportable"]["runtimes"][runtime]
        assert found["error"] == error.message
    timed = _timed(run, "unexportable")
    assert {("torch-eager", 1), ("torch-int8", 1), ("predict", 1)} <= timed
    assert ("torch-eager", usable_cores()) in timed
    assert not any(r.model == "unexportable" and r.runtime in errors for r in run.records)


def test_rows_per_runtime(run):
    threads = sorted({1, usable_cores()})
    want = {(r, t) for r in RUNTIMES for t in threads} | {("predict", 1)}
    assert _timed(run, "tiny") == want
    prepare = {r.runtime: r.value for r in run.records if r.metric == "prepare_s"}
    assert set(prepare) >= set(RUNTIMES) and all(v >= 0 for v in prepare.values())
    found = run.details["latency"]["tiny"]["runtimes"]
    assert set(found) == set(RUNTIMES)
    assert [found[r]["exact"] for r in RUNTIMES] == [True, True, False, False]
    assert found["onnxruntime"]["export"]["n_agents_export"] > 0
    parity = {
        (r.runtime, r.n_agents): r.value
        for r in run.records
        if r.model == "tiny" and r.metric == "parity_max_abs_m"
    }
    assert {r for r, _ in parity} == {"onnxruntime", "onnxruntime-int8", "torch-int8"}
    assert max(v for (r, _), v in parity.items() if r == "onnxruntime") < 1e-4
    assert not any(e.model == "tiny" for e in run.errors)


def test_a_runtime_that_does_not_apply_costs_its_rows_only(run):
    errors = {e.message.split()[0]: e.message for e in run.errors if e.model == "no_linear"}
    assert set(errors) == {"onnxruntime-int8", "torch-int8"}
    assert (
        errors["torch-int8"].startswith("torch-int8 not timed:")
        and "Linear" in errors["torch-int8"]
    )
    assert "quantises" in errors["onnxruntime-int8"]
    found = run.details["latency"]["no_linear"]["runtimes"]
    assert all("unavailable" in found[r] for r in errors)
    assert {r for r, _ in _timed(run, "no_linear")} == {"torch-eager", "onnxruntime", "predict"}


def test_records_cover_the_sweep_and_the_fits(run):
    p50 = {
        r.n_agents: r.value
        for r in run.records
        if r.model == "unexportable"
        and r.metric == "latency_p50_ms"
        and r.runtime == "torch-eager"
        and r.threads == 1
    }
    assert sorted(p50) == [1, 4, 16, 64] and all(v > 0 for v in p50.values())
    metrics = {r.metric for r in run.records}
    for m in ("latency_p90_ms", "latency_p99_ms", "latency_iqr_ms", "latency_peak_mem_mb"):
        assert m in metrics
    for m in ("fit_c0_ms", "fit_c1_ms_per_agent", "fit_c2_ms_per_agent2", "fit_gflops_per_s"):
        assert m in metrics
    floors = [r for r in run.records if r.metric == "floor_ms" and r.model == "unexportable"]
    assert floors and all(np.isfinite(r.value) and r.value > 0 for r in floors)
    tput = [r for r in run.records if r.metric == "throughput_sps"]
    assert {r.runtime for r in tput if r.model == "tiny"} == {*RUNTIMES, "predict"}
    assert all(r.batch == THROUGHPUT_BATCH and r.n_agents == 4 for r in tput)
    gemm = run.details["latency"]["machine"]
    assert gemm["gemm"]["best_gflops"] > 0 and gemm["gemm_after"]["best_gflops"] > 0


def test_every_cell_records_its_stability_and_the_run_its_load(run):
    cells = [r for r in run.records if r.metric == "latency_p50_ms" and r.batch == 1]
    for metric in ("latency_spread", "latency_drift", "latency_unstable", "latency_attempts"):
        got = [r for r in run.records if r.metric == metric and r.batch == 1]
        assert len(got) == len(cells), metric
    assert {r.value for r in run.records if r.metric == "latency_unstable"} <= {0.0, 1.0}
    assert all(r.value == 1.0 for r in run.records if r.metric == "latency_attempts")  # quick
    assert all(r.device is None for r in cells)  # the CPU: left out of the file
    ratios = [r for r in run.records if r.metric == "latency_thread_ratio"]
    if usable_cores() > 1:
        assert ratios and all(r.threads == usable_cores() and r.value > 0 for r in ratios)
    machine = run.details["latency"]["machine"]
    for key in ("loadavg_start", "loadavg_end"):
        assert machine[key] is None or len(machine[key]) == 3
    assert machine["timing"]["max_spread"] > 0
    assert "torch_parallel" in run.header.threads


def test_a_slow_module_is_timed_for_throughput_at_a_smaller_batch():
    from mpbench.profile.settings import THROUGHPUT_BATCH, THROUGHPUT_CALL_S
    from mpbench.run.cost.latency import throughput_batch

    assert throughput_batch(None) == throughput_batch(1.0) == THROUGHPUT_BATCH
    assert throughput_batch(THROUGHPUT_CALL_S * 1e3 / 10) == 10
    assert throughput_batch(5 * THROUGHPUT_CALL_S * 1e3) == 1
    assert throughput_batch(THROUGHPUT_CALL_S * 1e3 / 10) == 10


def test_latency_agents_time_fewer_agent_counts_than_are_counted():
    settings = CostSettings(agent_counts=(1, 4, 16), table_agents=10, latency_agents=(33,))
    assert settings.sweep() == (1, 4, 10, 16)
    assert settings.latency_sweep() == (10, 33)
    assert settings.identity()["latency_agents"] == [33]
    assert "latency_agents" not in CostSettings().identity()
    assert CostSettings().latency_sweep() == CostSettings().sweep()
