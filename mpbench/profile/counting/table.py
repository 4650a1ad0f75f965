"""`profile_table(model_name, n_agents_list)`: the text behind `mpbench profile MODEL --agents ..`.

Sections: parameters; the module tree to `depth` with its parameters and MACs per N (the
"fvcore" count, mpbench's rules); MACs per op and, where the model has one, per analytic
component; every counter's total per N with its coverage (and the paper's method); the free
ops; the unsupported ops of each counter with the MACs mpbench counts for them.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass

from tabulate import tabulate

from mpbench.core.contract import TorchPredictor
from mpbench.core.errors import MpbenchError
from mpbench.core.task import Task, resolve_task
from mpbench.models.registry import create_model
from mpbench.profile.counting import (
    COUNTERS,
    MacCount,
    count_macs,
    counter_names,
    paper_method_gflops,
)
from mpbench.profile.params import parameter_summary


@dataclass(frozen=True)
class TableSettings:
    depth: int = 2  #: module tree levels below the root
    tablefmt: str = "simple"
    counters: tuple[str, ...] = COUNTERS
    breakdown: str = "fvcore"  #: the counter whose per-module and per-op numbers are shown


def _macs(n: int | None) -> str:
    return "-" if n is None else f"{n:,}"


def _coverage(c: MacCount) -> str:
    cov = c.coverage
    return "unknown" if cov is None else f"{100 * cov:.1f}%"


def _counts(model, ns: Sequence[int], counters: Sequence[str]) -> dict[str, dict[int, MacCount]]:
    """counter -> N -> count; a counter a model has no form for (analytic) is left out."""
    out: dict[str, dict[int, MacCount]] = {}
    for counter in counters:
        try:
            out[counter] = {n: count_macs(model, n, counter) for n in ns}
        except MpbenchError:
            if counter != "analytic":
                raise
    return out


def module_rows(module, counts: dict[int, MacCount], depth: int) -> list[list[str]]:
    """The module tree to `depth`: indented name, type, parameters, MACs per N."""
    rows = []
    for path, m in module.named_modules():
        level = path.count(".") + 1 if path else 0
        if level > depth:
            continue
        name = path or "(model)"
        params = sum(p.numel() for p in m.parameters())
        macs = [_macs(c.by_module.get(path)) for c in counts.values()]
        rows.append([name, type(m).__name__, f"{params:,}", *macs])
    return rows


def _breakdown(counts: dict[int, MacCount], largest_first: bool = True) -> list[list[str]]:
    """Rows of by_op keys (ops, or components in their form's order) with MACs per N."""
    keys: dict[str, int] = {}
    for c in counts.values():
        for k, v in c.by_op.items():
            keys[k] = max(keys.get(k, 0), v)
    order = sorted(keys, key=lambda k: -keys[k]) if largest_first else list(keys)
    return [[k, *[_macs(c.by_op.get(k, 0)) for c in counts.values()]] for k in order]


def total_rows(counts: dict[str, dict[int, MacCount]]) -> list[list[str]]:
    """Per counter and N: MACs (coverage); then the paper's 'GFLOPs' from fvcore-raw."""
    rows = [
        [counter, *[f"{_macs(c.macs)} ({_coverage(c)})" for c in by_n.values()]]
        for counter, by_n in counts.items()
    ]
    if "fvcore-raw" in counts:
        paper = [f"{paper_method_gflops(c):.6f}" for c in counts["fvcore-raw"].values()]
        rows.append(["paper's method: 0.5 x fvcore-raw / 1e9 ('GFLOPs')", *paper])
    return rows


def _free_rows(counts: dict[str, dict[int, MacCount]]) -> list[list[str]]:
    rows = []
    for counter, by_n in counts.items():
        last = by_n[max(by_n)]
        if last.free:
            ops = ", ".join(
                f"{op.removeprefix('aten::')} {n}" for op, n in sorted(last.free.items())
            )
            rows.append([counter, ops])
    return rows


def _unsupported_rows(counts: dict[str, dict[int, MacCount]]) -> list[list[str]]:
    rows = []
    for counter, by_n in counts.items():
        for n, c in by_n.items():
            for op, calls in sorted(c.unsupported.items()):
                macs = c.unsupported_macs.get(op)
                rows.append([counter, n, op, calls, "no rule" if macs is None else f"{macs:,}"])
    return rows


def profile_table(
    model_name: str,
    n_agents_list: Sequence[int],
    settings: TableSettings | None = None,
    task: Task | None = None,
) -> str:
    """Per-module and per-op MACs of model `model_name`, made for `task` (default: Argoverse
    1's), at each N, then every counter's totals with coverage, free and unsupported ops (MACs;
    FLOPs = 2 x MACs)."""
    s = settings or TableSettings()
    ns = sorted(set(n_agents_list))
    if not ns:
        raise MpbenchError("give at least one agent count (--agents N ...)")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # random-weights warnings: counts do not use weights
        model = create_model(model_name, task=task)
    summary = parameter_summary(model)
    head = [f"{model_name} ({resolve_task(task).caption()}): {summary.note}"]
    if not isinstance(model, TorchPredictor):
        return "\n".join([*head, "not a torch model: no MACs to count"]) + "\n"
    counters = [c for c in s.counters if c in counter_names()]
    counts = _counts(model, ns, list(dict.fromkeys([s.breakdown, *counters])))
    cols = [f"N={n}" for n in ns]
    fmt = s.tablefmt
    brk = counts[s.breakdown]
    parts = [
        "\n".join(head) + "; MACs of one forward pass (B=1), FLOPs = 2 x MACs",
        f"modules ({s.breakdown}, subtrees included):\n"
        + tabulate(
            module_rows(model.module, brk, s.depth), ["module", "type", "params", *cols], fmt
        ),
        f"ops ({s.breakdown}):\n" + tabulate(_breakdown(brk), ["op", *cols], fmt),
    ]
    if "analytic" in counts:
        parts.append(
            "analytic components:\n"
            + tabulate(_breakdown(counts["analytic"], False), ["component", *cols], fmt)
        )
    shown = {k: v for k, v in counts.items() if k in counters}
    parts.append(
        "MACs by counter (coverage):\n" + tabulate(total_rows(shown), ["counter", *cols], fmt)
    )
    free = _free_rows(shown)
    if free:
        parts.append(
            f"free ops by convention (calls at N={ns[-1]}):\n"
            + tabulate(free, ["counter", "op calls"], fmt, maxcolwidths=[None, 80])
        )
    unsupported = _unsupported_rows(shown)
    parts.append(
        "unsupported ops (MACs by mpbench's rules):\n"
        + tabulate(unsupported, ["counter", "N", "op", "calls", "MACs"], fmt)
        if unsupported
        else "unsupported ops: none"
    )
    return "\n\n".join(parts) + "\n"
