"""A table as cells, rendered to Markdown (tabulate), LaTeX (booktabs) or CSV, and the escaping
of user text in each format.

The cost tables build a `Table` of already formatted cells from records and hand it here; the
measured block and the *reported* block (published figures) are kept apart in every format.
Every string that reaches LaTeX or a Markdown table goes through `tex_escape` / `md_escape`.
"""

from __future__ import annotations

import csv
import io
import re
from dataclasses import dataclass, field

from mpbench.core.errors import MpbenchError

FORMATS = ("md", "tex", "csv")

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


def tex_code(text: str) -> str:
    """`tex_escape`, with `code` spans (Markdown's backticks) set in \\texttt."""
    pieces = str(text).split("`")
    return "".join(
        f"\\texttt{{{tex_escape(p)}}}" if i % 2 else tex_escape(p) for i, p in enumerate(pieces)
    )


def tex_notes(notes: list[str]) -> list[str]:
    """A table's notes as LaTeX lines under its tabular, in small type (none if no notes)."""
    if not notes:
        return []
    body = ["    " + tex_code(n.replace("\n", " ")) + r"\par" for n in notes]
    return [r"  \par\smallskip", r"  {\footnotesize", *body, "  }"]


def md_escape(text: str) -> str:
    """Text safe in a Markdown table cell (no column breaks)."""
    return str(text).replace("|", r"\|")


@dataclass
class Table:
    caption: str
    headers: list[str]
    rows: list[list[str]]  #: measured rows, formatted cells
    align: list[str] | None = None  #: "left" / "right" per column (default: first left)
    reported: list[list[str]] = field(default_factory=list)  #: published rows, own block
    reported_label: str = ""  #: what the reported block is (citation), shown above it
    notes: list[str] = field(default_factory=list)
    raw: list[list[str]] | None = None  #: full-precision cells for CSV (default: rows)
    csv_headers: list[str] | None = None  #: the columns of `raw` (default: headers)

    def aligns(self) -> list[str]:
        return self.align or ["left"] + ["right"] * (len(self.headers) - 1)


def to_md(t: Table) -> str:
    from tabulate import tabulate

    def grid(rows: list[list[str]]) -> str:
        cells = [[md_escape(c) for c in r] for r in rows]
        return tabulate(
            cells, headers=t.headers, tablefmt="github", disable_numparse=True, colalign=t.aligns()
        )

    parts = [t.caption, "", grid(t.rows) if t.rows else "(nothing measured)"]
    if t.notes:
        parts += ["", *(f"- {md_escape(n)}" for n in t.notes)]
    if t.reported:
        parts += ["", f"*reported*: {t.reported_label}", "", grid(t.reported)]
    return "\n".join(parts) + "\n"


def to_tex(t: Table) -> str:
    spec = "".join("l" if a == "left" else "r" for a in t.aligns())
    ncol = len(t.headers)

    def line(cells: list[str]) -> str:
        return "    " + " & ".join(tex_escape(c) for c in cells) + r" \\"

    out = [
        r"% mpbench table; needs \usepackage{booktabs}",
        r"\begin{table}[t]",
        r"  \centering",
        f"  \\caption{{{tex_escape(t.caption)}}}",
        f"  \\begin{{tabular}}{{{spec}}}",
        r"    \toprule",
        line(t.headers),
        r"    \midrule",
    ]
    out += [line(r) for r in t.rows] or [f"    \\multicolumn{{{ncol}}}{{l}}{{(nothing)}} \\\\"]
    if t.reported:
        label = tex_escape(f"reported: {t.reported_label}")
        out += [r"    \midrule", f"    \\multicolumn{{{ncol}}}{{l}}{{\\textit{{{label}}}}} \\\\"]
        out += [r"    \midrule", *(line(r) for r in t.reported)]
    out += [r"    \bottomrule", r"  \end{tabular}", *tex_notes(t.notes), r"\end{table}"]
    return "\n".join(out) + "\n"


def to_csv(t: Table) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["source", *(t.csv_headers or t.headers)])
    for r in t.raw if t.raw is not None else t.rows:
        w.writerow(["measured", *r])
    width = len(t.csv_headers or t.headers)
    for r in t.reported:
        w.writerow(["reported", *r, *[""] * (width - len(r))])
    return buf.getvalue()


def render_table(t: Table, fmt: str) -> str:
    """`t` as one of FORMATS."""
    if fmt not in FORMATS:
        raise MpbenchError(f"--format {fmt!r}: choose one of {', '.join(FORMATS)}")
    return {"md": to_md, "tex": to_tex, "csv": to_csv}[fmt](t)
