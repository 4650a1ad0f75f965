"""The paper's Table 2, measured: its systems' architectures counted and timed side by side
(`results/paper-table2/`, `python -m mpbench.bench.paper_table2`).

Every row of the paper's Table 2 (`paper.REPORTED_EFFICIENCY`) is matched with the registered
models of the same architecture (`SYSTEMS`): the five reference architectures (family
"reference"), the paper's own models and VectorNet. The measured block shows mpbench's
parameters, MACs and GFLOPs (2 x MACs, every op counted; and by the paper's method, 0.5 x
fvcore's default MACs) at the run's scene size, their ratios to the published figures, and the
1-thread p50 on each runtime; the published figures are a block of their own, marked
*reported*. A measured parameter count more than `PARAMS_GAP` off the published one is flagged
and its note says why (`GAP_NOTES`).
"""

from __future__ import annotations

from mpbench.report import sessions
from mpbench.report.layout import Table
from mpbench.report.lookup import (
    fmt,
    latency_cell,
    pick,
    run_errors,
    runtime_settings,
    sweep_outliers,
    table_agents,
    unstable_notes,
)
from mpbench.run.records import RunFile

#: Published row -> the registered models of that architecture, the first the one ranked.
SYSTEMS: dict[str, tuple[str, ...]] = {
    "HOME": ("home",),
    "GOHOME": ("gohome",),
    "CtsConv": ("ctsconv",),
    "R18-k3-c1-r100": ("r18_k3_c1_r100",),
    "R18-k3-c1-r400": ("r18_k3_c1_r400",),
    "VectorNet": ("vectornet",),
    "Ours": (
        "set_transformer_goals",
        "set_transformer",
        "set_transformer_paper",
        "lstm_mhsa_goals",
        "lstm_mhsa",
    ),
}
#: A measured parameter count this far off the published one (relative) is flagged.
PARAMS_GAP = 0.20
#: Why a flagged row's parameters differ from the published ones.
GAP_NOTES: dict[str, str] = {
    "R18-k3-c1-r100": "VectorNet's 246 K is not a ResNet-18 (11.2 M without its classifier): "
    "it fits a net 32 channels wide without the stages' strides (a 7 x 7 stem 60 -> 32 and 16 3 "
    "x 3 convolutions 32 -> 32: 241,536 weights), whose k5 / k7 rows (509 K, 902 K) and "
    "0.66 / 10.56 GFLOPs follow the same arithmetic; mpbench builds the ResNet-18 the name says "
    "(`mpbench/models/reference/r18.py`). The published count also leaves the decoder out.",
    "HOME": "HOME's text gives the structure, not every width: mpbench's encoder-decoder "
    "widths (32-512) are a choice (`mpbench/models/reference/home.py`).",
    "GOHOME": "widths and layer counts are mpbench's choices where the text gives none "
    "(width 64, four graph layers: `mpbench/models/reference/gohome.py`).",
    "CtsConv": "Ummenhofer's layer widths (32 x 3, 64, 64) on a 2-D kernel grid of 8 x 8 "
    "cells over 3 t_obs car features; ECCO does not give its CtsConv baseline's sizes "
    "(`mpbench/models/reference/ctsconv.py`).",
}
GAP_NOTES["R18-k3-c1-r400"] = GAP_NOTES["R18-k3-c1-r100"]
GAP_NOTES["Ours"] = (
    "one published row for five models: its 0.1 M is the transformers' (the authors' own 3-mode "
    "configuration, set_transformer_paper, 0.1006 M; mpbench's 6-mode set_transformer 0.11 M, "
    "and 0.13 M with goals, whose goal encoder and goal attention are mpbench's reading of the "
    "paper); the LSTMs are 0.02-0.03 M."
)
TABLE2_RUNTIMES_THREADS = 1


def table2_models() -> list[str]:
    """Every model of the table, in its order."""
    return [m for models in SYSTEMS.values() for m in models]


def _ratio(measured: float | None, published: float) -> float | None:
    return None if measured is None or not published else measured / published


def _measures(run: RunFile, model: str, n: int) -> dict[str, float | None]:
    recs = run.records
    params = pick(recs, model, "params", kind="complexity")
    macs = pick(recs, model, "macs", counter="fvcore", n_agents=n)
    return {
        "params_m": None if params is None else params / 1e6,
        "gmacs": None if macs is None else macs / 1e9,
        "gflops": None if macs is None else 2 * macs / 1e9,
        "paper": pick(recs, model, "gflops_paper_method", counter="fvcore-raw", n_agents=n),
    }


def table2(run: RunFile) -> Table:
    """Table 2 measured at the run's scene size, the published rows in their own block."""
    from mpbench.report.paper import EFFICIENCY_CITATION, REPORTED_EFFICIENCY

    n, recs = table_agents(run), run.records
    published = {r.model: r for r in REPORTED_EFFICIENCY}
    timed = [rt for rt, th in runtime_settings(run) if th == TABLE2_RUNTIMES_THREADS]
    timed = [rt for rt in timed if rt != "predict"] + [rt for rt in timed if rt == "predict"]
    headers = [
        "System",
        "Model",
        "Params (M)",
        f"GFLOPs (2 x MACs), N={n}",
        "GFLOPs by the paper's method",
        f"GMACs, N={n}",
        "Params ÷ published",
        "GFLOPs ÷ published",
        *(f"{rt} p50 (ms)" for rt in timed),
    ]
    outliers = sweep_outliers(recs)
    rows, notes, flagged, origin = [], [], [], []
    for system, models in SYSTEMS.items():
        rep = published[system]
        for m in models:
            v = _measures(run, m, n)
            gap = _ratio(v["params_m"], rep.params_m)
            mark = " †" if gap is not None and abs(gap - 1) > PARAMS_GAP else ""
            if mark and system not in flagged and system in GAP_NOTES:
                flagged.append(system)
            lat = dict(threads=TABLE2_RUNTIMES_THREADS, n_agents=n, batch=1)
            origin.append(sessions.row_sessions(recs, m, ("complexity", "latency")))
            rows.append(
                [
                    system,
                    m,
                    fmt(v["params_m"], ".4f"),
                    fmt(v["gflops"], ".4f"),
                    fmt(v["paper"], ".5f"),
                    fmt(v["gmacs"], ".4f"),
                    fmt(gap, ".2f") + mark,
                    fmt(_ratio(v["gflops"], rep.gflops), ".2f"),
                    *(latency_cell(recs, m, ".3f", outliers, runtime=rt, **lat) for rt in timed),
                ]
            )
    blank = [""] * len(timed)
    reported = [
        [r.model, "", f"{r.params_m:g}", f"{r.gflops:g}", "", "", "", "", *blank]
        for r in REPORTED_EFFICIENCY
    ]
    notes.append(
        f"Measured: one scene of N = {n} agents (B = 1), the maps of each model's example "
        "scene. GFLOPs ÷ published compares the correct count (2 x MACs) with the published "
        "figure; the paper's own method is 0.5 x fvcore's default MACs (what its script "
        "printed). Latency: 1 thread, p50 of one forward pass of the module. The reported "
        "rows' GFLOPs are as each paper printed them, under its own convention and scene."
    )
    notes += [f"† {s}: measured parameters more than 20 % off the published; {GAP_NOTES[s]}"
              for s in flagged]  # fmt: skip
    if not timed:
        notes.append("Latency not measured in this run (complexity suite only).")
    notes += unstable_notes(run, [c for row in rows for c in row[8:]])  # the latency cells
    notes += run_errors(run, ("complexity", "latency"), "not measured")  # why a cell is empty
    table = Table(
        caption=f"The paper's Table 2, measured (N = {n} agents)",
        headers=headers,
        rows=rows,
        reported=reported,
        reported_label=f"{EFFICIENCY_CITATION} (its rows copied from each system's paper)",
        notes=notes,
    )
    return sessions.attach(table, run, origin)


def sweep_table(run: RunFile) -> Table:
    """Correct GFLOPs (2 x fvcore MACs) of every model of the table against the agent count."""
    ns = sorted({r.n_agents for r in run.records if r.metric == "macs" and r.counter == "fvcore"})
    rows = []
    for m in table2_models():
        cells = [pick(run.records, m, "macs", counter="fvcore", n_agents=k) for k in ns]
        if any(c is not None for c in cells):
            rows.append([m, *(fmt(None if c is None else 2 * c / 1e9, ".4g") for c in cells)])
    return Table(
        caption="GFLOPs (2 x MACs) against the agent count N (one scene, example maps)",
        headers=["Model", *(f"N={k}" for k in ns)],
        rows=rows,
    )


def ranking(run: RunFile) -> list[tuple[str, str, float | None, float]]:
    """(system, model, measured GFLOPs, published GFLOPs) of each system's first model,
    cheapest measured first (unmeasured last)."""
    from mpbench.report.paper import REPORTED_EFFICIENCY

    n = table_agents(run)
    published = {r.model: r.gflops for r in REPORTED_EFFICIENCY}
    out = [
        (s, ms[0], _measures(run, ms[0], n)["gflops"], published[s]) for s, ms in SYSTEMS.items()
    ]
    return sorted(out, key=lambda r: (r[2] is None, r[2] if r[2] is not None else 0.0))


def ranking_section(run: RunFile) -> list[str]:
    """paper-check.md's section: Table 2 re-ranked by measured cost, and whether the published
    order by FLOPs survives; [] for a run without the reference architectures."""
    ranked = ranking(run)
    if sum(g is not None for _, _, g, _ in ranked) < 2 or not any(
        g is not None for s, _, g, _ in ranked if s not in ("Ours", "VectorNet")
    ):
        return []
    n = table_agents(run)
    by_paper = sorted(ranked, key=lambda r: r[3])
    paper_rank = {s: i + 1 for i, (s, *_) in enumerate(by_paper)}
    lines = [
        f"## Table 2 re-ranked by measured cost (one scene of N = {n} agents)",
        "",
        "| measured rank | system | model | GFLOPs (2 x MACs) | published GFLOPs "
        "| published rank |",
        "| ---: | --- | --- | ---: | ---: | ---: |",
    ]
    for i, (s, m, g, p) in enumerate(ranked, start=1):
        lines.append(f"| {i} | {s} | {m} | {fmt(g, '.4g')} | {p:g} | {paper_rank[s]} |")
    measured_order = [s for s, _, g, _ in ranked if g is not None]
    paper_order = [s for s, *_ in by_paper if s in measured_order]
    same = measured_order == paper_order
    lines += [
        "",
        "The published order by FLOPs "
        + ("survives" if same else "does not survive")
        + " a consistent count (every system counted by the same rules at the same scene size): "
        f"measured {' < '.join(measured_order)}; published {' < '.join(paper_order)}.",
        "",
    ]
    return lines
