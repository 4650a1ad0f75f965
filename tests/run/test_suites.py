"""`mpbench run` with every suite, end to end on a small synthetic source and two models
(one numpy, one torch), quick timings: records of every kind, resumable, and every output file."""

from __future__ import annotations

import json

import pytest

from mpbench.cli import main
from mpbench.data.bulk import LoadOptions
from mpbench.profile.settings import CostSettings
from mpbench.run.record_rows import record_dicts
from mpbench.run.suites import SUITES, run_suites

DATA = "synthetic:scenes=60,seed=5"
MODELS = ["constant_velocity", "lstm_mhsa"]
#: torch-compile is left out (tens of seconds to compile; tests/profile/runtimes compiles one model)
RUNTIMES = ("torch-eager", "onnxruntime", "torch-int8")
COST = CostSettings(agent_counts=(1, 4, 16, 64), table_agents=10, quick=True, runtimes=RUNTIMES)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    opts = LoadOptions(cache_dir=out / "cache", progress=False)
    return run_suites(MODELS, data=DATA, out=out, load_options=opts, cost=COST, quick=True)


def test_records_of_every_suite(run):
    kinds = {(r.model, r.kind) for r in run.records}
    every = {(m, k) for m in MODELS for k in (*SUITES, "breakdown")}
    assert kinds == every | {("lstm_mhsa@torch-int8", k) for k in ("accuracy", "breakdown")}
    assert not run.errors
    macs = {
        r.n_agents: r.value for r in run.records if r.metric == "macs" and r.counter == "fvcore"
    }
    assert sorted(macs) == [1, 4, 10, 16, 64] and macs[64] > macs[16] > macs[1] > 0
    timed = {
        (r.runtime, r.threads)
        for r in run.records
        if r.model == "lstm_mhsa" and r.metric == "latency_p50_ms"
    }
    assert {(r, 1) for r in (*RUNTIMES, "predict")} <= timed
    cv = {r.runtime for r in run.records if r.model == "constant_velocity" and r.kind == "latency"}
    assert cv == {"predict"}
    parity = [
        r.value
        for r in run.records
        if r.metric == "parity_max_abs_m" and r.runtime == "onnxruntime"
    ]
    assert len(parity) >= 3 and max(parity) < 1e-4
    assert run.details["latency"]["machine"]["gemm"]


def test_outputs_and_resume(run, capsys):
    from mpbench.report.outputs import write_outputs

    write_outputs(run)
    folder = run.path.parent
    written = (
        "accuracy.md",
        "efficiency.md",
        "efficiency.tex",
        "efficiency-runtimes.csv",
        "latency.md",
        "latency.tex",
        "latency.png",
        "pareto.png",
        "paper-check.md",
        "latency_data.md",
        "latency_data.tex",
        "latency_data.png",
    )
    for name in written:
        assert (folder / name).stat().st_size > 0, name
    eff = (folder / "efficiency.md").read_text()
    assert "| lstm_mhsa" in eff and "*reported*" in eff and "Command: `" in eff
    rows = [[c.strip() for c in line.split("|")[1:-1]] for line in eff.splitlines()]
    int8 = [r for r in rows if r[:2] == ["lstm_mhsa", "torch-int8"]]
    assert "Runtimes:" in eff and len(int8) == 1
    assert int8[0][2] == "no" and int8[0][-2] == "FDE@1" and int8[0][-1][0] in "+-"
    before = len(record_dicts(json.loads(run.path.read_text())))
    again = run_suites(
        MODELS, data=DATA, out=folder, cost=COST, quick=True,
        load_options=LoadOptions(cache_dir=folder / "cache", progress=False),
    )  # fmt: skip
    assert len(again.records) == before  # everything was recorded: nothing measured twice
    err = capsys.readouterr().err
    assert "latency already in" in err and "latency-data already in" in err


def test_quick_and_full_runs_never_share_a_folder(run):
    code = main(["run", "--model", "constant_velocity", "--data", DATA, "--out",
                 str(run.path.parent), "--suite", "accuracy"])  # fmt: skip
    assert code == 2  # the folder holds a quick run with other agent counts
