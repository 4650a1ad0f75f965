"""The multi-thread collapse marked on a latency suite's records."""

from __future__ import annotations

import pytest

from mpbench.profile.stability import thread_collapse
from mpbench.run.cost.marks import mark_thread_collapse
from mpbench.run.records import Record


def _cell(metric, value, threads, n=4, runtime="torch-eager"):
    return Record("m", metric, value, None, "", 1, "latency", n_agents=n, runtime=runtime,
                  threads=threads, batch=1)  # fmt: skip


def test_thread_collapse_marks_the_multi_thread_cell_only():
    assert thread_collapse(1.5, 1.0, 1.5) and not thread_collapse(1.4, 1.0, 1.5)
    records = [
        _cell("latency_p50_ms", 1.0, 1),
        _cell("latency_unstable", 0.0, 1),
        _cell("latency_p50_ms", 2.43, 2),  # the collapse: 2.4 x its 1-thread p50
        _cell("latency_unstable", 0.0, 2),
        _cell("latency_p50_ms", 0.8, 1, n=8),
        _cell("latency_unstable", 0.0, 1, n=8),
        _cell("latency_p50_ms", 0.6, 2, n=8),  # faster with 2 threads: fine
        _cell("latency_unstable", 0.0, 2, n=8),
        _cell("latency_p50_ms", 9.0, 2, runtime="onnxruntime"),  # no 1-thread twin
        _cell("latency_unstable", 0.0, 2, runtime="onnxruntime"),
    ]
    out = mark_thread_collapse(records, ratio=1.5)
    flags = {(r.n_agents, r.threads, r.runtime): r.value for r in out
             if r.metric == "latency_unstable"}  # fmt: skip
    assert flags == {
        (4, 1, "torch-eager"): 0.0,
        (4, 2, "torch-eager"): 1.0,
        (8, 1, "torch-eager"): 0.0,
        (8, 2, "torch-eager"): 0.0,
        (4, 2, "onnxruntime"): 0.0,
    }
    ratios = {(r.n_agents, r.runtime): r.value for r in out if r.metric == "latency_thread_ratio"}
    assert ratios == pytest.approx({(4, "torch-eager"): 2.43, (8, "torch-eager"): 0.75})
    assert len(out) == len(records) + 2
