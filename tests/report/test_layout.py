"""Escaping user text for LaTeX and Markdown, and a Table in each format."""

from __future__ import annotations

import csv
import io

import pytest

from mpbench.core.errors import MpbenchError
from mpbench.report.layout import (
    FORMATS,
    Table,
    md_escape,
    render_table,
    tex_code,
    tex_escape,
)
from tests.report.helpers import balanced, columns, md_rows, tex_rows


def test_tex_escape_everything():
    assert tex_escape("_&%#${}~^\\") == (
        r"\_\&\%\#\$\{\}\textasciitilde{}\textasciicircum{}\textbackslash{}"
    )
    assert tex_escape("a — b ± c") == r"a --- b $\pm$ c"
    assert md_escape("a|b") == r"a\|b"
    assert tex_code("run `a_b --c` now") == r"run \texttt{a\_b --c} now"


def table() -> Table:
    return Table(
        caption="Cost of model_1 & co: 100% {sure}",
        headers=["Model", "MACs"],
        rows=[["a_b", "1.0"], ["c|d", "2.0"]],
        reported=[["Ours"]],
        reported_label="the paper",
        notes=["a note"],
    )


def test_a_table_in_every_format():
    md = render_table(table(), "md")
    assert md.startswith("Cost of model_1 & co: 100% {sure}\n")
    assert [r[0] for r in md_rows(md)] == ["Model", "a_b", r"c\|d", "Model", "Ours"]
    assert "- a note" in md and "*reported*: the paper" in md
    tex = render_table(table(), "tex")
    assert r"\caption{Cost of model\_1 \& co: 100\% \{sure\}}" in tex and balanced(tex)
    assert {columns(r) for r in tex_rows(tex) if "multicolumn" not in r} == {2, 1}
    assert tex.index(r"\end{tabular}") < tex.index(r"a note\par") < tex.index(r"\end{table}")
    rows = list(csv.reader(io.StringIO(render_table(table(), "csv"))))
    assert rows == [["source", "Model", "MACs"], ["measured", "a_b", "1.0"],
                    ["measured", "c|d", "2.0"], ["reported", "Ours", ""]]  # fmt: skip
    assert FORMATS == ("md", "tex", "csv")
    with pytest.raises(MpbenchError, match="--format 'html'"):
        render_table(table(), "html")
