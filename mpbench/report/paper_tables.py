"""The paper style of the accuracy and efficiency tables (`mpbench table RUN --style paper`).

Both are cut from the full tables' own rows and cells (the same numbers, bold and marks): the
rows and columns chosen, a one-sentence caption (task, data, what K and ± mean), footnote lines
for what makes a shown number not to be trusted as it stands (a latency mark, a model with
fewer modes than K, probabilities scored renormalised, a model's own fallbacks, failures, a
model without parameters), and the provenance in comments (`paper_notes`, `paper_style`).
"""

from __future__ import annotations

from mpbench.core.errors import MpbenchError
from mpbench.report import accuracy, sessions
from mpbench.report.accuracy_columns import columns, few_modes_notes, scored_at, table_ks
from mpbench.report.cost_tables import EFFICIENCY_KINDS, bank_notes, efficiency_table
from mpbench.report.layout import Table
from mpbench.report.lookup import (
    FELL_BACK_MARK,
    MISSING,
    REMEASURED_MARK,
    UNSTABLE_MARK,
    has_mark,
    table_agents,
)
from mpbench.report.paper_notes import (
    Ask,
    data_text,
    failed_models,
    failure_notes,
    missing_notes,
    provenance,
    qualnames,
    task_text,
)
from mpbench.report.paper_style import (
    PAPER_FORMATS,
    Choice,
    Head,
    PaperTable,
    choose_columns,
    choose_rows,
    escape,
    render,
)
from mpbench.run.records import RunFile

PAPER_KINDS = ("accuracy", "efficiency")  #: the kinds `--style paper` renders
INPUT = Choice("Input", "input")
#: The efficiency columns a paper table shows unless --columns says otherwise, by the start
#: of their header (the agent count follows some): the paper's Table 2 and the two runtimes.
EFFICIENCY_DEFAULT = (
    "Params (M)",
    "ADE K=1 (m)",
    "MACs (M), N=",
    "GFLOPs, N=",
    "eager p50 (ms)",
    "ORT p50 (ms)",
)
AGENTS_IN_HEADER = ", N="  #: how an efficiency header names its agent count
P50_HEADER = " p50 (ms)"  #: the end of a latency column's header
ORT_HEADER, ORT_RUNTIME = "ORT p50 (ms)", "onnxruntime"  #: the ONNX Runtime column
#: What each latency column of the efficiency table times, for the caption.
LATENCY_TEXT = {
    "eager p50 (ms)": "eager: the module on torch eager",
    ORT_HEADER: "ORT: the module on ONNX Runtime",
    "predict p50 (ms)": "predict: the whole call, features included",
}
#: A footnote per latency mark a shown cell carries (`lookup`).
MARK_NOTES = {
    UNSTABLE_MARK: "unstable timing, not to be quoted: it failed the run's stability checks "
    "(run.json: latency_spread, latency_drift, latency_thread_ratio)",
    REMEASURED_MARK: "re-measured: its cell was timed again, with every runtime timed with it, "
    "after an unstable attempt (run.json: latency_attempts)",
    FELL_BACK_MARK: "torch.compile fell back to eager for a frame of the module: not a "
    "compiled time (run.json: latency_fell_back)",
}
_BEST_MODE = {
    "fde": "by final error",
    "ade": "by average error (--min-criterion ade, not the official rule)",
    "independent": "minADE and minFDE each minimised on its own (--min-criterion "
    "independent, not the official rule)",
}


def paper_table(run: RunFile, ask: Ask) -> str:
    """The paper style of `ask.kind`'s table, as Markdown or LaTeX."""
    if ask.kind not in PAPER_KINDS:
        raise MpbenchError(
            f"--style paper: for --kind {' or '.join(PAPER_KINDS)}, not {ask.kind!r}"
        )
    if ask.fmt not in PAPER_FORMATS:
        raise MpbenchError(
            f"--format {ask.fmt!r} with --style paper: choose {' or '.join(PAPER_FORMATS)} "
            "(the CSV of the full style has every column at full precision)"
        )
    build = accuracy_paper if ask.kind == "accuracy" else efficiency_paper
    table, models = build(run, ask)
    kinds = ("accuracy",) if ask.kind == "accuracy" else EFFICIENCY_KINDS
    table.provenance = provenance(run, ask, models, kinds)
    return render(table)


# --- accuracy -------------------------------------------------------------------------------
def _accuracy_caption(run: RunFile, rows: list, cols: list) -> str:
    """One sentence: the task, the data and its scenes, what each K means, MR's threshold, ±."""
    h = run.header
    shown = {r.model for r in rows}
    ns = sorted({r.n for r in run.select("accuracy") if r.model in shown and r.k is not None})
    scenes = "/".join(map(str, ns)) or "0"
    parts = [f"Accuracy, {task_text(h)}, on {data_text(h)} ({scenes} scenes)"]
    ks = sorted({c.k for c in cols})
    crit = h.settings.get("min_criterion", accuracy.OFFICIAL_CRITERION)
    parts += [
        "K=1: the most probable mode" if k == 1 else
        f"K={k}: the best of the {k} most probable modes {_BEST_MODE.get(crit, crit)}"
        for k in ks
    ]  # fmt: skip
    if any(c.metric == "MR" for c in cols):
        threshold = h.settings.get("miss_threshold_m", 2.0)
        parts.append(f"MR: the share of scenes whose best final error exceeds {threshold:g} m")
    seeds = sorted({r.seeds for r in rows if r.seeds and r.spread})
    if seeds:
        n = "/".join(map(str, seeds))
        parts.append(
            f"a row 'MODEL (n seeds)' is the mean over n = {n} training seeds, ± their standard "
            "deviation"
        )
    higher = [f"K={c.k} {c.metric}" for c in cols if not c.lower_is_better]
    better = f"lower is better ({', '.join(higher)}: higher)" if higher else "lower is better"
    parts.append(f"{better}, the best of each column in bold")
    return "; ".join(parts) + "."


def _accuracy_notes(run: RunFile, ask: Ask, rows: list, cols: list) -> list[str]:
    """Footnotes: models with fewer modes than a shown K (the full table's own note), other
    empty cells, renormalised probabilities, the models' own notes, failures."""
    names = list(dict.fromkeys(r.model for r in rows))
    out = few_modes_notes(run, names, cols)
    missing: dict[str, list[str]] = {}
    for r in rows:
        modes = run.models.get(r.model, {}).get("modes")
        for c in cols:
            short = modes is not None and c.k > int(modes)
            if r.values[c.key] is None and not short and scored_at(run, r.model, c.k):
                missing.setdefault(r.model, []).append(f"K={c.k} {c.metric}")
    out += missing_notes(missing)
    renormalised = accuracy.renormalised_text([x for x in run.records if x.model in names])
    out += [renormalised.strip()] if renormalised else []
    details = run.details.get("accuracy", {})
    out += [n for m in names for n in details.get(m, {}).get("notes", [])]
    return out + failure_notes(run, ask, ("accuracy",))


def accuracy_paper(run: RunFile, ask: Ask) -> tuple[PaperTable, list[str]]:
    """The accuracy table's paper style, and the models of its measured rows."""
    fmt = ask.fmt
    records = run.select("accuracy")
    every_col = columns(table_ks(run, records))  # the full table's: a set per K of the run
    every = accuracy.measured_rows(records, run.models, every_col)
    names = [r.model for r in every]
    chosen_rows = choose_rows(ask.models, names, qualnames(run), failed_models(run, ("accuracy",)))
    rows = [every[i] for i in chosen_rows]
    by_choice = {Choice(f"K={c.k} {c.metric}{c.unit}", c.csv_name()): c for c in every_col}
    choices = [INPUT, *by_choice]
    chosen = choose_columns(ask.columns, choices, choices, "accuracy")
    cols = [by_choice[c] for c in chosen if c is not INPUT]

    def cells(r: accuracy.Row, best_of: dict) -> list[str]:
        out = [escape(r.label, fmt)]
        for choice in chosen:
            col = by_choice.get(choice)
            if col is None:
                out.append(escape(r.input_kind or MISSING, fmt))
            elif r.values[col.key] is None:
                out.append(escape(MISSING, fmt))
            else:
                out.append(accuracy._cell(r, col, fmt, best_of))
        return out

    heads = [Head("Model")] + [
        Head(f"{by_choice[c].metric}{by_choice[c].unit}", f"K={by_choice[c].k}")
        if c in by_choice else Head(c.header, align="left")
        for c in chosen
    ]  # fmt: skip
    best_of = accuracy.best(rows, every_col)
    published = accuracy.reported_rows(every_col) if ask.reported else []
    spread = any(r.spread.get(c.key) is not None for r in published for c in cols)
    from mpbench.report.paper import CITATION, REPORTED_LABEL

    table = PaperTable(
        fmt,
        _accuracy_caption(run, rows, cols),
        heads,
        [cells(r, best_of) for r in rows],
        label="tab:mpbench-accuracy",
        reported=[cells(r, {}) for r in published],
        reported_label=REPORTED_LABEL,
        reported_source=f"{CITATION}; published figures, not measured by mpbench, not "
        "compared with the rows above" + (", ± as the paper gives it" if spread else ""),
        footnotes=_accuracy_notes(run, ask, rows, cols),
    )
    return table, list(dict.fromkeys(r.model for r in rows))


# --- efficiency -----------------------------------------------------------------------------
def _without_sessions(table: Table) -> Table:
    """The full table without its session column (paper style says it in comments)."""
    if sessions.HEADER not in table.headers:
        return table
    i = table.headers.index(sessions.HEADER)
    table.headers = table.headers[:i] + table.headers[i + 1 :]
    table.rows = [r[:i] + r[i + 1 :] for r in table.rows]
    table.reported = [r[:i] + r[i + 1 :] for r in table.reported]
    return table


def _efficiency_head(header: str, align: str) -> Head:
    """A header as a paper shows it: the agent count left to the caption, the runtimes'
    columns under one p50 label in LaTeX."""
    text = header.split(AGENTS_IN_HEADER)[0]
    if text.endswith(P50_HEADER):
        return Head(text.removesuffix(P50_HEADER).strip(), P50_HEADER.strip(), align, text)
    return Head(text, align=align)


def _efficiency_caption(run: RunFile, shown: list[str]) -> str:
    """One sentence: the scene, the task, what each chosen kind of column counts or times."""
    h = run.header
    parts = []
    if "Params (M)" in shown:
        parts.append("parameters in millions")
    if any(s.startswith(("MACs", "GFLOPs, N=")) for s in shown):
        gflops = ", GFLOPs = 2 x MACs" if any(s.startswith("GFLOPs, N=") for s in shown) else ""
        parts.append(f"MACs by mpbench's count{gflops}")
    if "GFLOPs by the paper's method" in shown:
        parts.append("the paper's method: 0.5 x fvcore's default MACs")
    if any("default: MACs" in s for s in shown):
        parts.append("'default': a library counter as it ships, with the share of MACs it sees")
    runtimes = [text for header, text in LATENCY_TEXT.items() if header in shown]
    if runtimes:
        cpu = f" of {h.cpu}" if h.cpu else ""
        parts.append(f"p50 latency of one call on 1 CPU thread{cpu} ({'; '.join(runtimes)})")
    if "ADE K=1 (m)" in shown:
        parts.append(f"ADE (K=1, the most probable mode) on {data_text(h)}")
    n = table_agents(run)
    return f"Cost of one scene of {n} agents, {task_text(h)}: " + "; ".join(parts) + "."


def _efficiency_notes(
    run: RunFile, ask: Ask, full: Table, rows: list[int], cols: list[int]
) -> list[str]:
    """Footnotes: the latency marks of the shown cells, the models without parameters (where
    Params is shown), empty cells, failures."""
    cells = [full.rows[i][j] for i in rows for j in cols]
    out = [f"{m}: {text}" for m, text in MARK_NOTES.items() if any(has_mark(c, m) for c in cells)]
    models = [full.rows[i][0] for i in rows]
    if "Params (M)" in [full.headers[j] for j in cols]:
        out += [n for n in bank_notes(run) if n.partition(":")[0] in models]
    missing = {
        full.rows[i][0]: [full.headers[j] for j in cols if full.rows[i][j] == MISSING] for i in rows
    }
    found = run.details.get("complexity", {})
    why = {
        m: d["macs"]
        for m, d in found.items()
        if isinstance(d, dict) and isinstance(d.get("macs"), str)
    }
    out += missing_notes(missing, why) + _static_notes(run, models, [full.headers[j] for j in cols])
    return out + failure_notes(run, ask, EFFICIENCY_KINDS)


def _static_notes(run: RunFile, models: list[str], shown: list[str]) -> list[str]:
    """Which shown models' ORT column timed static-shape graphs (one per agent count)."""
    if ORT_HEADER not in shown:
        return []
    from mpbench.profile.runtimes.ort_static import STATIC_NOTE

    found = run.details.get("latency", {})
    static = [
        m
        for m in dict.fromkeys(models)
        if ((found.get(m) or {}).get("runtimes") or {}).get(ORT_RUNTIME, {}).get("onnx_shapes")
        == "static"
    ]
    return [f"{STATIC_NOTE} (--onnx-shapes static): ORT of {', '.join(static)}"] if static else []


def efficiency_paper(run: RunFile, ask: Ask) -> tuple[PaperTable, list[str]]:
    """The efficiency table's paper style, and the models of its measured rows."""
    from mpbench.report.paper import EFFICIENCY_CITATION

    full = _without_sessions(efficiency_table(run, ask.reported))
    choices = [Choice(h, h) for h in full.headers[1:]]
    default = [c for c in choices if c.header.startswith(EFFICIENCY_DEFAULT)]
    chosen = choose_columns(ask.columns, choices, default, "efficiency")
    cols = [1 + choices.index(c) for c in chosen]
    models = [r[0] for r in full.rows]
    rows = choose_rows(ask.models, models, qualnames(run), failed_models(run, EFFICIENCY_KINDS))

    def cells(row: list[str]) -> list[str]:
        return [escape(row[j], ask.fmt) for j in (0, *cols)]

    table = PaperTable(
        ask.fmt,
        _efficiency_caption(run, [c.header for c in chosen]),
        [Head("Model"), *(_efficiency_head(full.headers[j], full.aligns()[j]) for j in cols)],
        [cells(full.rows[i]) for i in rows],
        label="tab:mpbench-efficiency",
        reported=[cells(r) for r in full.reported],
        reported_source=f"{EFFICIENCY_CITATION}; Argoverse 1 test set, published figures, not "
        "measured by mpbench",
        footnotes=_efficiency_notes(run, ask, full, rows, cols),
    )
    return table, [models[i] for i in rows]
