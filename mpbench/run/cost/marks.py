"""Marks the latency suite sets on its records once every cell of a model is known: the
multi-thread collapse (`mpbench.profile.stability.thread_collapse`: a cell timed with several
threads whose p50 is the ratio or more times its 1-thread twin's)."""

from __future__ import annotations

import math
from dataclasses import replace

from mpbench.profile.stability import P50, THREAD_RATIO, UNSTABLE, thread_collapse
from mpbench.run.records import Record


def _cell(r: Record) -> tuple:
    return (r.model, r.kind, r.runtime, r.n_agents, r.n_polylines, r.batch, r.device, r.source,
            r.scene_id)  # fmt: skip


def mark_thread_collapse(records: list[Record], ratio: float) -> list[Record]:
    """`records` with, per cell timed at more than one thread that has a 1-thread twin (same
    model, runtime, N, batch, device), a `latency_thread_ratio` record (p50 / 1-thread p50) and
    its `latency_unstable` record set to 1 where `thread_collapse` says so."""
    one = {_cell(r): r.value for r in records if r.metric == P50 and r.threads == 1}
    collapsed, out = set(), []
    for r in records:
        if r.metric == P50 and (r.threads or 1) > 1 and _cell(r) in one:
            base = one[_cell(r)]
            out.append(replace(r, metric=THREAD_RATIO, value=r.value / base if base else math.nan))
            if thread_collapse(r.value, base, ratio):
                collapsed.add((_cell(r), r.threads))
    marked = [
        replace(r, value=1.0) if r.metric == UNSTABLE and (_cell(r), r.threads) in collapsed else r
        for r in records
    ]
    return marked + out
