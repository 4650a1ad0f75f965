"""`mpbench table RUN --style paper`: the parts every paper table shares.

A paper table is what a paper takes from a run: the rows (`--models`, wildcard patterns as
`mpbench list` takes them, order kept) and columns (`--columns`, names as the full table's
header or CSV columns) chosen, a one-sentence caption, the marks that make a number not to be
trusted explained in footnote lines under it, and the provenance (records, data and its content
hash, each session's git revision and command, the command that rendered it) in comments above
it: `%` lines in LaTeX, an HTML comment in Markdown, never a column inside it. The tables
themselves are built in `paper_tables`.
"""

from __future__ import annotations

import fnmatch
from collections.abc import Sequence
from dataclasses import dataclass, field

from mpbench.core.errors import MpbenchError
from mpbench.report.layout import md_escape, tex_code, tex_escape

STYLES = ("full", "paper")  #: `mpbench table --style`
DEFAULT_STYLE = "full"
PAPER_FORMATS = ("md", "tex")  #: what paper style renders (CSV stays the full table's)
LIST_SEPARATOR = ","  #: between --models patterns and --columns names
MD_CAPTION = "Table: "  #: before a Markdown caption, as pandoc takes a table's caption


@dataclass(frozen=True)
class Choice:
    """A column a paper table can show: the full table's header and its CSV name."""

    header: str
    csv: str

    def label(self) -> str:
        """The header, with the CSV name where it differs: "K=1 ADE (m) (K1_ADE)"."""
        same = self.csv.casefold() == self.header.casefold()
        return self.header if same else f"{self.header} ({self.csv})"

    def matches(self, name: str) -> bool:
        return name.casefold() in (self.header.casefold(), self.csv.casefold())


@dataclass(frozen=True)
class Head:
    """A column's header: its name, under a group label shared by neighbours ("K=6")."""

    name: str
    group: str = ""
    align: str = "right"  #: "left" for text, "right" for numbers
    text: str = ""  #: the header on one line (Markdown); default: the group, then the name

    def flat(self) -> str:
        return self.text or f"{self.group} {self.name}".strip()


@dataclass
class PaperTable:
    """A paper table for one format: `rows` and `reported` cells are final for `fmt`; the
    caption, headers, footnotes and provenance are plain text, escaped when rendered."""

    fmt: str
    caption: str
    heads: list[Head]
    rows: list[list[str]]
    label: str  #: the LaTeX \\label
    reported: list[list[str]] = field(default_factory=list)
    reported_label: str = "reported"  #: what the published block is, in italics
    reported_source: str = ""  #: where its figures are from
    footnotes: list[str] = field(default_factory=list)
    provenance: list[str] = field(default_factory=list)


def split_list(text: str) -> list[str]:
    """A comma-separated option's items, stripped, empty ones dropped."""
    return [p.strip() for p in text.split(LIST_SEPARATOR) if p.strip()]


def choose_columns(
    text: str | None, choices: Sequence[Choice], default: Sequence[Choice], kind: str
) -> list[Choice]:
    """The columns `--columns` names (each a header or CSV name, any case; names may hold
    commas themselves, as 'MACs (M), N=10' does, so the longest name that fits is taken first);
    `default` when not given. A name that is none of them is a one-line error listing them."""
    if text is None:
        return list(default)
    if not split_list(text):
        raise MpbenchError("--columns: give one or more column names, comma-separated")
    words = [w.strip() for w in text.split(LIST_SEPARATOR)]
    chosen: list[Choice] = []
    i = 0
    while i < len(words):
        if not words[i]:
            i += 1
            continue
        for j in range(len(words), i, -1):
            name = LIST_SEPARATOR.join(words[i:j])
            found = [c for c in choices if c.matches(name) or c.matches(_spaced(name))]
            if found:
                chosen += [c for c in found[:1] if c not in chosen]
                i = j
                break
        else:
            valid = "; ".join(c.label() for c in choices)
            raise MpbenchError(
                f"--columns {words[i]!r}: not a column of the {kind} table (Model is always "
                f"first; choose from: {valid})"
            )
    return chosen


def _spaced(name: str) -> str:
    """A name rejoined with ', ', as headers such as 'MACs (M), N=10' are written."""
    return name.replace(LIST_SEPARATOR, f"{LIST_SEPARATOR} ")


def matches(model: str, pattern: str, qualnames: dict[str, str]) -> bool:
    """Whether a wildcard pattern matches a model's name or its `package.name`, as in
    `mpbench list`."""
    return fnmatch.fnmatchcase(model, pattern) or fnmatch.fnmatchcase(
        qualnames.get(model, ""), pattern
    )


def choose_rows(
    text: str | None, models: Sequence[str], qualnames: dict[str, str], failed: Sequence[str] = ()
) -> list[int]:
    """The indices of the rows (by model name, in table order) that `--models` patterns match,
    pattern by pattern (a row once); every row when not given. A pattern that matches no row is
    a one-line error, unless it matches a model of `failed` (whose failure a footnote says) and
    another gives a row."""
    if text is None:
        return list(range(len(models)))
    patterns = split_list(text)
    if not patterns:
        raise MpbenchError("--models: give one or more patterns, comma-separated")
    out: list[int] = []
    for p in patterns:
        hits = [i for i, m in enumerate(models) if matches(m, p, qualnames)]
        if not hits and not any(matches(m, p, qualnames) for m in failed):
            rows = ", ".join(dict.fromkeys(models)) or "none"
            raise MpbenchError(f"--models {p!r}: matches no row of the table (rows: {rows})")
        out += [i for i in hits if i not in out]
    if not out:
        asked = [m for m in failed if any(matches(m, p, qualnames) for p in patterns)]
        raise MpbenchError(
            f"--models {text!r}: matches only models that failed ({', '.join(asked)}), no row"
        )
    return out


def escape(text: str, fmt: str) -> str:
    """User text in a cell of `fmt`."""
    return md_escape(text) if fmt == "md" else tex_escape(text)


# --- rendering ------------------------------------------------------------------------------
def _comment_text(line: str) -> str:
    """A line safe in a comment: no line break (which would end a LaTeX comment), and no `^^`
    (TeX reads `^^M` as one, before it sees the comment)."""
    return " ".join(str(line).split()).replace("^^", "^ ^")


def to_md(t: PaperTable) -> str:
    from tabulate import tabulate

    def grid(rows: list[list[str]]) -> str:
        align = ["left", *(h.align for h in t.heads[1:])]
        headers = [md_escape(h.flat()) for h in t.heads]
        return tabulate(
            rows, headers=headers, tablefmt="github", disable_numparse=True, colalign=align
        )

    notes = [_comment_text(p).replace("-->", "-- >") for p in t.provenance]
    parts = ["<!--", *notes, "-->"] if notes else []
    parts += [f"{MD_CAPTION}{md_escape(t.caption)}", "", grid(t.rows)]
    if t.footnotes:
        parts += ["", *(f"- {md_escape(n)}" for n in t.footnotes)]
    if t.reported:
        label = f"*{md_escape(t.reported_label)}*: {md_escape(t.reported_source)}"
        parts += ["", label, "", grid(t.reported)]
    return "\n".join(parts) + "\n"


def _groups(heads: Sequence[Head]) -> list[tuple[str, int, int]]:
    """Runs of neighbouring columns of one group label: (label, first, last), 1-based."""
    runs: list[tuple[str, int, int]] = []
    for i, h in enumerate(heads, start=1):
        if not h.group:
            continue
        if runs and runs[-1][0] == h.group and runs[-1][2] == i - 1:
            runs[-1] = (h.group, runs[-1][1], i)
        else:
            runs.append((h.group, i, i))
    return runs


def _tex_row(cells: Sequence[str]) -> str:
    return "    " + " & ".join(cells) + r" \\"


def _tex_head(t: PaperTable) -> list[str]:
    """The header rows: where columns have group labels, a first row with each label over its
    columns (ruled below) and the other columns' names, then the grouped columns' names."""
    names = [tex_escape(h.name) for h in t.heads]
    runs = _groups(t.heads)
    if not runs:
        return [_tex_row(names)]
    starts = {a: (label, b) for label, a, b in runs}
    top = []
    for i, (h, name) in enumerate(zip(t.heads, names, strict=True), start=1):
        if not h.group:
            top.append(name)
        elif i in starts:
            label, last = starts[i]
            top.append(f"\\multicolumn{{{last - i + 1}}}{{c}}{{{tex_escape(label)}}}")
    rules = " ".join(f"\\cmidrule(lr){{{a}-{b}}}" for _, a, b in runs)
    below = [name if h.group else "" for h, name in zip(t.heads, names, strict=True)]
    return [_tex_row(top), f"    {rules}", _tex_row(below)]


def to_tex(t: PaperTable) -> str:
    ncol = len(t.heads)
    out = [f"% {_comment_text(p)}" for p in t.provenance]
    out += [
        r"% needs \usepackage{booktabs}",
        r"\begin{table}[t]",
        r"  \centering",
        f"  \\caption{{{tex_escape(t.caption)}}}",
        f"  \\label{{{t.label}}}",
        f"  \\begin{{tabular}}{{l{''.join(h.align[0] for h in t.heads[1:])}}}",
        r"    \toprule",
        *_tex_head(t),
        r"    \midrule",
        *(_tex_row(r) for r in t.rows),
    ]
    footnotes = list(t.footnotes)
    if t.reported:
        out += [r"    \midrule", f"    \\multicolumn{{{ncol}}}{{l}}{{\\textit{{reported}}}} \\\\"]
        out += [r"    \midrule", *(_tex_row(r) for r in t.reported)]
        footnotes.append(f"{t.reported_label}: {t.reported_source}")
    out += [r"    \bottomrule", r"  \end{tabular}"]
    if footnotes:
        out += [r"  \par\smallskip", r"  {\footnotesize"]
        out += [f"    {tex_code(n)}\\par" for n in footnotes]
        out.append("  }")
    return "\n".join([*out, r"\end{table}"]) + "\n"


def render(t: PaperTable) -> str:
    return to_md(t) if t.fmt == "md" else to_tex(t)
