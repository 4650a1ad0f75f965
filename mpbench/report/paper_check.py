"""`paper-check.md`: the paper's Table 2 rows for its own model (and VectorNet) beside what
mpbench measures for the same architectures, by the paper's method and correctly.

The paper (Table 2, "Ours": 0.1 M parameters, 0.018 GFLOPs) counted with fvcore's default
handles, which skip `aten::lstm` and every attention kernel without a handle, and its script
printed 0.5 x MACs as FLOPs. The correct figure is 2 x MACs with every op counted. The paper
does not say how many agents its scene had, so the correct count is given across the sweep and
the agent count at which it would equal the published figure is interpolated. A run with the
reference architectures (`mpbench.report.table2`) adds the whole table re-ranked by measured
cost.
"""

from __future__ import annotations

import itertools
import math

from mpbench.core.task import AV1 as PAPER_TASK
from mpbench.report.lookup import MISSING, fmt, models_of, pick, table_agents
from mpbench.report.measured import measured_text
from mpbench.report.table2 import SYSTEMS, ranking_section
from mpbench.run.records import RunFile

#: Published row -> the registered models of the same architecture (Table 2's own mapping).
SAME_ARCHITECTURE = {row: SYSTEMS[row] for row in ("Ours", "VectorNet")}


def _gflops(run: RunFile, model: str) -> dict[int, float]:
    """Correct GFLOPs (2 x mpbench's MACs) per agent count."""
    out = {}
    for r in run.records:
        if r.model == model and r.metric == "macs" and r.counter == "fvcore":
            out[r.n_agents] = 2 * r.value / 1e9
    return dict(sorted(out.items()))


def _paper_gflops(run: RunFile, model: str) -> dict[int, float]:
    """GFLOPs by the paper's method per agent count (the raw sweep)."""
    recs = (r for r in run.records if r.model == model and r.metric == "gflops_paper_method")
    return dict(sorted((r.n_agents, r.value) for r in recs))


def _n(x: float | None) -> str:
    return "beyond the sweep" if x is None else f"{x:.0f}"


def agents_matching(curve: dict[int, float], target: float) -> float | None:
    """The agent count at which `curve` (N -> GFLOPs, increasing) reaches `target`,
    interpolated log-log; None outside the measured range."""
    pts = sorted(curve.items())
    for (n0, g0), (n1, g1) in itertools.pairwise(pts):
        if g0 <= target <= g1 and g0 > 0:
            if g1 == g0:
                return float(n0)
            t = (math.log(target) - math.log(g0)) / (math.log(g1) - math.log(g0))
            return math.exp(math.log(n0) + t * (math.log(n1) - math.log(n0)))
    return None


def _summary(run: RunFile, rep, models: tuple[str, ...], n: int) -> list[str]:
    """One paragraph: the paper's claim against the counts of its own architectures."""
    parts = []
    for m in models:
        correct = _gflops(run, m).get(n)
        paper = pick(run.records, m, "gflops_paper_method", n_agents=n)
        if correct is None or paper is None:
            continue
        match = agents_matching(_gflops(run, m), rep.gflops)
        parts.append(
            f"`{m}`: {correct:.4f} GFLOPs correctly, {paper:.5f} by the paper's method "
            f"({correct / paper:.1f}x less); the published {rep.gflops:g} GFLOPs is its correct "
            f"count at about {_n(match)} agents"
        )
    if not parts:
        return []
    return [f"**Summary** (one scene of {n} agents): " + "; ".join(parts) + ".", ""]


def paper_check(run: RunFile) -> str:
    from mpbench.report.paper import EFFICIENCY_CITATION, REPORTED_EFFICIENCY

    n = table_agents(run)
    reported = {r.model: r for r in REPORTED_EFFICIENCY}
    lines = [
        "# Paper check: the efficiency claim of Table 2",
        "",
        f"Published: {EFFICIENCY_CITATION}. Measured: this run, one scene of N agents, B = 1. "
        "GFLOPs by the paper's method = 0.5 x fvcore's default MACs (what its script printed); "
        "correct = 2 x MACs with every op counted (mpbench's rules; fvcore, torch's "
        "FlopCounterMode and the analytic count agree within 1 %).",
        "",
        "This run: " + measured_text(run, models=models_of(run, "complexity")),
        "",
    ]
    task = run.header.task_obj()
    if not task.same_shape(PAPER_TASK):
        lines += [
            f"**Not like for like:** the published figures are for the {PAPER_TASK.caption()}; "
            f"this run's models are sized for the {task.caption()}, so their counts differ by "
            "construction. Compare the published row with a run of the av1 task.",
            "",
        ]
    lines += _summary(run, reported["Ours"], SAME_ARCHITECTURE["Ours"][:1], n)
    for row, models in SAME_ARCHITECTURE.items():
        rep = reported[row]
        lines += [
            f"## {row} (published: {rep.params_m:g} M parameters, ADE {rep.ade:.2f} m, "
            f"{rep.gflops:g} GFLOPs)",
            "",
            "| model | params (M) | GFLOPs, paper's method, N="
            f"{n} | GFLOPs, correct, N={n} | correct / paper's method | fvcore default sees "
            "| N where correct = published | N where the paper's method = published |",
            "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
        ]
        for m in models:
            params = pick(run.records, m, "params", kind="complexity")
            paper = pick(run.records, m, "gflops_paper_method", n_agents=n)
            curve = _gflops(run, m)
            correct = curve.get(n)
            seen = pick(run.records, m, "coverage", counter="fvcore-raw", n_agents=n)
            ratio = correct / paper if correct and paper else None
            match = agents_matching(curve, rep.gflops)
            by_paper = agents_matching(_paper_gflops(run, m), rep.gflops)
            lines.append(
                f"| {m} | {fmt(None if params is None else params / 1e6, '.4f')} "
                f"| {fmt(paper, '.5f')} | {fmt(correct, '.5f')} "
                f"| {MISSING if ratio is None else f'{ratio:.1f}x'} "
                f"| {MISSING if seen is None else f'{100 * seen:.0f} %'} "
                f"| {_n(match) if curve else MISSING} "
                f"| {_n(by_paper) if paper is not None else MISSING} |"
            )
        lines += ["", "Correct GFLOPs against the agent count:", ""]
        ns = sorted({k for m in models for k in _gflops(run, m)})
        lines.append("| model | " + " | ".join(f"N={k}" for k in ns) + " |")
        lines.append("| --- |" + " ---: |" * len(ns))
        for m in models:
            curve = _gflops(run, m)
            lines.append(f"| {m} | " + " | ".join(fmt(curve.get(k), ".4g") for k in ns) + " |")
        lines.append("")
    lines += ranking_section(run)
    lines += [
        "The architectures are mpbench's sound versions of the paper's models (see each "
        "model's docstring for the deviations: e.g. `set_transformer` predicts 6 modes), "
        "beside `set_transformer_paper`, the public code's own configuration (3 modes, its "
        "100,605 parameters). ADE is not compared here: the published figure is on the "
        "Argoverse 1 test set, this run's on its own data.",
        "",
    ]
    return "\n".join(lines)
