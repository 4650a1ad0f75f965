"""Accuracy tables like the paper's Table 1, rendered from run records (never recomputed).

Rows per model: Model, Input, K=1 ADE and FDE, K=6 minADE, minFDE, MR and brier-minFDE, two
decimals, the best (lowest) measured value of each column in bold when at least two models have
one (ties all bold). Formats: Markdown (via tabulate), LaTeX (booktabs, written here; needs
`\\usepackage{booktabs}`; every user string escaped) and CSV (full precision, one `source` column
saying "measured" or "reported").

The paper's published rows (`mpbench.report.paper`) are added with `reported=True`, only as a
separate block labelled REPORTED_LABEL: never bolded, never compared with measured rows.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from mpbench.errors import MpbenchError
from mpbench.records import Record, RunFile

FORMATS = ("md", "tex", "csv")
TABLE_KINDS = ("accuracy", "efficiency", "latency", "latency-terms")
OFFICIAL_CRITERION = "fde"
MISSING = {"md": "—", "tex": "--", "csv": ""}


@dataclass(frozen=True)
class Column:
    key: str  #: ReportedRow field, and the CSV column's stem
    k: int
    metric: str  #: the record's metric name
    unit: str

    def csv_name(self) -> str:
        return f"K{self.k}_{self.metric}"


COLUMNS = (
    Column("ade", 1, "ADE", " (m)"),
    Column("fde", 1, "FDE", " (m)"),
    Column("min_ade", 6, "minADE", " (m)"),
    Column("min_fde", 6, "minFDE", " (m)"),
    Column("mr", 6, "MR", ""),
    Column("brier", 6, "brier-minFDE", ""),
)


@dataclass
class Row:
    model: str
    input_kind: str | None
    values: dict[str, float | None]  #: Column.key -> value
    spread: dict[str, float]  #: Column.key -> ± (reported rows only)
    reported: bool = False


# --- escaping -------------------------------------------------------------------------------
_TEX = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "—": "---",
    "±": r"$\pm$",
}
_TEX_RE = re.compile("|".join(re.escape(c) for c in _TEX))


def tex_escape(text: str) -> str:
    """Text safe in LaTeX: `\\ & % $ # _ { } ~ ^` escaped (and — and ± spelled in ASCII)."""
    return _TEX_RE.sub(lambda m: _TEX[m.group()], str(text))


def md_escape(text: str) -> str:
    return str(text).replace("|", r"\|")


# --- rows -----------------------------------------------------------------------------------
def _value(records: list[Record], model: str, col: Column) -> float | None:
    for r in reversed(records):
        if r.model == model and r.metric == col.metric and r.k == col.k:
            return None if math.isnan(r.value) else r.value
    return None


def measured_rows(records: list[Record], models: dict[str, dict] | None = None) -> list[Row]:
    """One row per model of the accuracy records, in the order they were recorded."""
    acc = [r for r in records if r.kind == "accuracy"]
    names = list(dict.fromkeys(r.model for r in acc if r.k is not None))
    meta = models or {}
    return [
        Row(
            model=n,
            input_kind=meta.get(n, {}).get("input_kind"),
            values={c.key: _value(acc, n, c) for c in COLUMNS},
            spread={},
        )
        for n in names
    ]


def reported_rows() -> list[Row]:
    from mpbench.report.paper import REPORTED_ROWS

    return [
        Row(
            r.model,
            r.input_kind,
            {c.key: r.values().get(c.key) for c in COLUMNS},  # the paper has no MR, brier
            dict(r.spread),
            reported=True,
        )
        for r in REPORTED_ROWS
    ]


def best(rows: list[Row]) -> dict[str, float]:
    """Column key -> the lowest value shown (2 decimals) among `rows`, for columns where at
    least two rows have a value."""
    out = {}
    for c in COLUMNS:
        vals = [round(r.values[c.key], 2) for r in rows if r.values[c.key] is not None]
        if len(vals) >= 2:
            out[c.key] = min(vals)
    return out


def _cell(row: Row, col: Column, fmt: str, best_of: dict[str, float]) -> str:
    v = row.values[col.key]
    if v is None:
        return MISSING[fmt]
    text = f"{v:.2f}"
    if col.key in row.spread:
        text += (
            f" ± {row.spread[col.key]:.2f}" if fmt == "md" else f"$\\pm${row.spread[col.key]:.2f}"
        )
    bold = not row.reported and col.key in best_of and round(v, 2) == best_of[col.key]
    if bold:
        text = f"**{text}**" if fmt == "md" else f"\\textbf{{{text}}}"
    return text


# --- captions -------------------------------------------------------------------------------
def _criterion(run: RunFile | None, records: list[Record]) -> str:
    if run is not None:
        return run.header.settings.get("min_criterion", OFFICIAL_CRITERION)
    crits = {r.min_criterion for r in records if r.min_criterion}
    return crits.pop() if len(crits) == 1 else OFFICIAL_CRITERION


_CRITERION_TEXT = {"independent": "minADE and minFDE minimised separately", "ade": "minimum ADE"}


def caption(run: RunFile | None, records: list[Record]) -> str:
    crit = _criterion(run, records)
    rule = (
        "minimum FDE (the official Argoverse rule)"
        if crit == OFFICIAL_CRITERION
        else f"{_CRITERION_TEXT.get(crit, crit)} (--min-criterion {crit}), NOT the official "
        "Argoverse rule (minimum FDE)"
    )
    ns = sorted({r.n for r in records if r.kind == "accuracy" and r.k is not None})
    n = "/".join(str(x) for x in ns) or "0"
    if run is None:
        splits = ", ".join(sorted({r.split for r in records})) or "?"
        where = f"split {splits}, n = {n} scenes"
        miss = ""
    else:
        h = run.header
        with_map = f", {h.n_with_map} with a map" if h.n_with_map is not None else ""
        where = (
            f"{h.data}, split {h.split}, n = {n} scenes (data {h.content_hash[:12]}); "
            f"maps {h.map}{with_map}"
        )
        miss = f", miss threshold {h.settings.get('miss_threshold_m', 2.0):g} m"
    return (
        f"Accuracy on {where}. K=6: top 6 modes by probability, best mode: {rule}{miss}. "
        "Lower is better; best measured value per column in bold."
    )


def run_errors(
    run: RunFile | None, kinds: tuple[str, ...] = ("accuracy",), prefix: str = "not scored"
) -> list[str]:
    """The run's failures in the suites `kinds`, as table notes."""
    errors = run.errors if run is not None else []
    return [f"{prefix}: {e}" for e in errors if e.kind in kinds]


# --- formats --------------------------------------------------------------------------------
def _headers(crit: str) -> list[str]:
    note = "" if crit == OFFICIAL_CRITERION else f" [best by {crit}, unofficial]"
    out = ["Model", "Input"]
    for c in COLUMNS:
        out.append(f"K={c.k} {c.metric}{c.unit}" + (note if c.k > 1 else ""))
    return out


def _md(rows: list[Row], report: list[Row], cap: str, crit: str, notes: list[str]) -> str:
    from tabulate import tabulate

    def body(rs: list[Row], best_of: dict) -> list[list[str]]:
        return [
            [md_escape(r.model), md_escape(r.input_kind or MISSING["md"])]
            + [_cell(r, c, "md", best_of) for c in COLUMNS]
            for r in rs
        ]

    align = ["left", "left"] + ["right"] * len(COLUMNS)
    headers = _headers(crit)

    def table(rs: list[Row], best_of: dict) -> str:
        if not rs:
            return "(no model scored)"
        return tabulate(
            body(rs, best_of),
            headers=headers,
            tablefmt="github",
            disable_numparse=True,
            colalign=align,
        )

    parts = [cap, "", table(rows, best(rows))]
    if notes:
        parts += ["", *(f"- {md_escape(x)}" for x in notes)]
    if report:
        from mpbench.report.paper import CITATION, REPORTED_LABEL

        parts += [
            "",
            f"*{REPORTED_LABEL}*: {CITATION}. Published figures, not measured by mpbench; "
            "not compared with the rows above.",
            "",
            tabulate(
                body(report, {}),
                headers=headers,
                tablefmt="github",
                disable_numparse=True,
                colalign=align,
            ),
        ]
    return "\n".join(parts) + "\n"


def _tex(rows: list[Row], report: list[Row], cap: str, crit: str, notes: list[str]) -> str:
    ncol = 2 + len(COLUMNS)
    k1 = sum(c.k == 1 for c in COLUMNS)
    k6 = len(COLUMNS) - k1
    k6_label = "K=6" if crit == OFFICIAL_CRITERION else f"K=6, best by {crit} (unofficial)"
    sub = " & ".join(tex_escape(f"{c.metric}{c.unit}") + r" $\downarrow$" for c in COLUMNS)

    def line(r: Row, best_of: dict) -> str:
        cells = [tex_escape(r.model), tex_escape(r.input_kind or "—")]
        cells += [_cell(r, c, "tex", best_of) for c in COLUMNS]
        return "    " + " & ".join(cells) + r" \\"

    out = [
        r"% mpbench accuracy table; needs \usepackage{booktabs}",
        r"\begin{table}[t]",
        r"  \centering",
        f"  \\caption{{{tex_escape(cap)}}}",
        f"  \\begin{{tabular}}{{ll{'r' * len(COLUMNS)}}}",
        r"    \toprule",
        f"    Model & Input & \\multicolumn{{{k1}}}{{c}}{{K=1}} & "
        f"\\multicolumn{{{k6}}}{{c}}{{{tex_escape(k6_label)}}} \\\\",
        f"    \\cmidrule(lr){{3-{2 + k1}}} \\cmidrule(lr){{{3 + k1}-{ncol}}}",
        f"     &  & {sub} \\\\",
        r"    \midrule",
    ]
    best_of = best(rows)
    out += [line(r, best_of) for r in rows]
    if not rows:
        out.append(f"    \\multicolumn{{{ncol}}}{{l}}{{(no model scored)}} \\\\")
    if report:
        from mpbench.report.paper import REPORTED_LABEL

        out += [
            r"    \midrule",
            f"    \\multicolumn{{{ncol}}}{{l}}{{\\textit{{{tex_escape(REPORTED_LABEL)}}}}} \\\\",
            r"    \midrule",
        ]
        out += [line(r, {}) for r in report]
    out += [r"    \bottomrule", r"  \end{tabular}", r"\end{table}"]
    out += [f"% {x}".replace("\n", " ") for x in notes]
    return "\n".join(out) + "\n"


def _csv(rows: list[Row], report: list[Row], run: RunFile | None, records: list[Record]) -> str:
    from mpbench.report.paper import CITATION

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["source", "model", "input", *(c.csv_name() for c in COLUMNS), "split", "n", "note"])
    crit = _criterion(run, records)
    split = run.header.split if run is not None else ""
    for r in rows:
        ns = {x.n for x in records if x.model == r.model and x.k is not None}
        vals = ["" if r.values[c.key] is None else repr(r.values[c.key]) for c in COLUMNS]
        note = "" if crit == OFFICIAL_CRITERION else f"K=6 best by {crit} (unofficial)"
        w.writerow(
            ["measured", r.model, r.input_kind or "", *vals, split, "/".join(map(str, ns)), note]
        )
    for r in report:
        vals = ["" if r.values[c.key] is None else repr(r.values[c.key]) for c in COLUMNS]
        spread = ", ".join(f"{k} ± {v}" for k, v in r.spread.items())
        note = CITATION + (f"; {spread}" if spread else "")
        w.writerow(["reported", r.model, r.input_kind or "", *vals, "", "", note])
    return buf.getvalue()


def accuracy_table(run: RunFile | Sequence[Record], fmt: str = "md", reported: bool = False) -> str:
    """The accuracy table of a run (or of bare records: no Input column, no data in the
    caption) as Markdown, LaTeX or CSV; the paper's rows in their own block if `reported`."""
    if fmt not in FORMATS:
        raise MpbenchError(f"--format {fmt!r}: choose one of {', '.join(FORMATS)}")
    file = run if isinstance(run, RunFile) else None
    records = file.select("accuracy") if file is not None else [r for r in run]
    rows = measured_rows(records, file.models if file is not None else None)
    report = reported_rows() if reported else []
    if fmt == "csv":
        return _csv(rows, report, file, records)
    cap, crit, notes = caption(file, records), _criterion(file, records), run_errors(file)
    return (_md if fmt == "md" else _tex)(rows, report, cap, crit, notes)


def render(path: Path, kind: str = "accuracy", fmt: str = "md", reported: bool = False) -> str:
    """`mpbench table RUN.json`: a table of a run file's records."""
    if kind not in TABLE_KINDS:
        raise MpbenchError(f"--kind {kind!r}: choose one of {', '.join(TABLE_KINDS)}")
    if fmt not in FORMATS:
        raise MpbenchError(f"--format {fmt!r}: choose one of {', '.join(FORMATS)}")
    run = RunFile.load(path)
    if kind == "accuracy":
        return accuracy_table(run, fmt, reported)
    from mpbench.report import cost_tables
    from mpbench.report.layout import render_table

    build = {
        "efficiency": lambda: cost_tables.efficiency_table(run, reported),
        "latency": lambda: cost_tables.latency_table(run),
        "latency-terms": lambda: cost_tables.latency_terms_table(run),
    }
    return render_table(build[kind](), fmt)


def write_accuracy_tables(run: RunFile) -> str:
    """Write `accuracy.md` and `accuracy.tex` beside the run file; return the Markdown."""
    from dataclasses import asdict

    from mpbench.atomic import atomic_write_text
    from mpbench.env import provenance

    md = accuracy_table(run, "md")
    header = asdict(run.header)
    atomic_write_text(run.path.parent / "accuracy.md", md.rstrip() + "\n\n" + provenance(header))
    tex = accuracy_table(run, "tex")
    atomic_write_text(
        run.path.parent / "accuracy.tex", f"% {header['command']} (git {header['git_sha']})\n{tex}"
    )
    return md


def models_table(pattern: str = "*", family: str | None = None) -> str:
    """`mpbench list`: the registered models matching a pattern (and family)."""
    from tabulate import tabulate

    from mpbench.registry import FAMILIES, list_models, model_info

    if family is not None and family not in FAMILIES:
        raise MpbenchError(f"--family {family!r}: choose one of {', '.join(FAMILIES)}")
    names = list_models(pattern, family)
    if not names:
        every = ", ".join(list_models()) or "none"
        raise MpbenchError(f"no registered model matches {pattern!r} (registered: {every})")
    rows = []
    for n in names:
        i = model_info(n)
        rows.append([n, i.family, i.input_kind, i.modes, "yes" if i.needs_map else "no", i.summary])
    headers = ["name", "family", "input", "modes", "needs map", "summary"]
    return tabulate(rows, headers=headers, tablefmt="github", disable_numparse=True) + "\n"
