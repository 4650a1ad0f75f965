"""The latency suite's honesty marks, end to end on a tiny model: torch.compile falling back to
eager (an LSTM dynamo cannot trace) recorded per cell and per compiled module and never quoted
as compiled in the tables; and, with thresholds no measurement meets, every cell re-measured
with all its systems together, every attempt kept in the details and the cells marked."""

from __future__ import annotations

from dataclasses import replace

import pytest

from mpbench.core.env import usable_cores
from mpbench.data.bulk import LoadOptions
from mpbench.profile import timing
from mpbench.profile.settings import CostSettings
from mpbench.report.cost_tables import latency_table
from mpbench.report.lookup import FELL_BACK_MARK, REMEASURED_MARK
from mpbench.report.runtime_table import FELL_BACK, runtimes_table
from mpbench.run.cost import latency as latency_suite
from mpbench.run.suites import run_suites
from tests.profile.runtimes.tiny import TinyLstm
from tests.registry_util import temp_model

DATA = "synthetic:scenes=20,seed=9"
RUNTIMES = ("torch-eager", "torch-compile")
COST = CostSettings(agent_counts=(1, 4), table_agents=4, quick=True, runtimes=RUNTIMES)
#: Quick timing re-measured once wherever a spread or drift is above ~0: always.
EVERY_CELL_AGAIN = replace(timing.QUICK, remeasure=1, max_spread=1e-12, max_drift=1e-12)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("marks")
    opts = LoadOptions(cache_dir=out / "cache", progress=False)
    with temp_model("tiny_lstm", TinyLstm, modes=2), pytest.MonkeyPatch.context() as mp:
        mp.setattr(timing, "QUICK", EVERY_CELL_AGAIN)
        mp.setattr(latency_suite, "THROUGHPUT_CALL_S", 1e6)
        yield run_suites(["tiny_lstm"], ("latency",), data=DATA, out=out, load_options=opts,
                         cost=COST)  # fmt: skip


def _cells(run, metric: str, **fields) -> dict:
    return {
        (r.runtime, r.threads, r.n_agents): r.value
        for r in run.records
        if r.metric == metric and all(getattr(r, k) == v for k, v in fields.items())
    }


def test_a_compile_fallback_is_recorded_per_cell_and_per_module(run):
    fell_back = _cells(run, "latency_fell_back", batch=1)
    threads = sorted({1, usable_cores()})
    assert set(fell_back) == {("torch-compile", t, n) for t in threads for n in (1, 4)}
    assert set(fell_back.values()) == {1.0}
    assert set(_cells(run, "latency_recompiles", batch=1).values()) == {0.0}
    failed = _cells(run, "compile_failed_frames")
    assert set(failed) == {("torch-compile", t, None) for t in threads}
    assert all(v >= 1 for v in failed.values())
    assert set(_cells(run, "throughput_fell_back").values()) == {1.0}
    dynamo = run.details["latency"]["tiny_lstm"]["runtimes"]["torch-compile"]["dynamo"]
    assert dynamo["skipped_at"] is not None
    reasons = dynamo["regions"]["1"]["counts"]["reasons"]
    assert any("LSTM" in why for why in reasons)


def test_a_fallback_is_never_quoted_as_compiled(run):
    table = runtimes_table(run)
    rows = {r[1]: dict(zip(table.headers, r, strict=True)) for r in table.rows}
    compiled = rows["torch-compile"]
    assert compiled["Speed-up over eager"] == FELL_BACK
    assert compiled["p50 (ms), N=4"].endswith(FELL_BACK_MARK)
    assert not rows["torch-eager"]["p50 (ms), N=4"].endswith(FELL_BACK_MARK)
    assert any(n.startswith(f"{FELL_BACK_MARK}: torch.compile fell back") for n in table.notes)
    assert any(n.startswith("tiny_lstm: torch-compile at 1 thread(s)") for n in table.notes)
    raw = table.raw[[r[1] for r in table.rows].index("torch-compile")]
    assert raw[4] == FELL_BACK  # the CSV quotes no speed-up either
    latency = latency_table(run)
    for row in latency.rows:
        assert all(c.endswith(FELL_BACK_MARK) == (row[1] == "torch-compile") for c in row[3:])


def test_a_remeasured_cell_remeasures_all_its_systems_and_keeps_every_attempt(run):
    attempts = _cells(run, "latency_attempts", batch=1)
    assert attempts and set(attempts.values()) == {2.0}  # every system, not the unstable only
    remeasured = run.details["latency"]["tiny_lstm"]["remeasured"]
    sweep = [c for c in remeasured if c["batch"] == 1]
    assert len(sweep) == len({(t, n) for _, t, n in attempts})
    for cell in sweep:
        timed = {rt for rt, t, n in attempts if (t, n) == (cell["threads"], cell["n_agents"])}
        assert set(cell["systems"]) == timed and cell["attempts"] == 2
        assert all(len(a) == 2 and a[-1]["reps"] > 0 for a in cell["systems"].values())
    one = [c for c in sweep if c["threads"] == 1]
    assert one and all("predict" in c["systems"] for c in one)
    assert any(c["batch"] > 1 for c in remeasured)  # throughput's cells too
    table = runtimes_table(run)
    eager = next(r for r in table.rows if r[1] == "torch-eager")
    assert REMEASURED_MARK in eager[3] and REMEASURED_MARK in eager[4]
    assert any(n.startswith(f"{REMEASURED_MARK}: re-measured") for n in table.notes)
