"""The LaTeX tables compile: each paper-style one, and the full accuracy and efficiency tables,
in a minimal document with booktabs, by pdflatex.

Skipped where pdflatex is not on PATH (CI does not install TeX: texlive-latex-base and
texlive-latex-recommended, which holds booktabs.sty, took 130 s and 151 MB to install here).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from mpbench.report.accuracy import accuracy_table
from mpbench.report.cost_tables import efficiency_table
from mpbench.report.layout import render_table
from tests.report.test_paper_tables import FULL_RUN, SEEDS_RUN, load, paper, tiny_run

PDFLATEX = shutil.which("pdflatex")
pytestmark = pytest.mark.skipif(
    PDFLATEX is None,
    reason="pdflatex not on PATH (apt-get install texlive-latex-base texlive-latex-recommended)",
)
DOCUMENT = (
    "\\documentclass{article}\n\\usepackage{booktabs}\n\\begin{document}\n%s\\end{document}\n"
)
#: What pdflatex's log says of a character no font has, which it does not count as an error.
MISSING_CHARACTER = "Missing character"
COMPILE_TIMEOUT_S = 120


def compile_tex(folder: Path, name: str, table: str) -> str:
    """Compile `table` in a minimal document; pdflatex's log (the test fails on any error)."""
    (folder / f"{name}.tex").write_text(DOCUMENT % table, encoding="utf-8")
    out = subprocess.run(
        [PDFLATEX, "-interaction=nonstopmode", "-halt-on-error", f"{name}.tex"],
        cwd=folder,
        capture_output=True,
        text=True,
        timeout=COMPILE_TIMEOUT_S,
    )
    log = (folder / f"{name}.log").read_text(encoding="utf-8", errors="replace")
    assert out.returncode == 0, log[-3000:]
    assert (folder / f"{name}.pdf").stat().st_size > 0
    return log


@pytest.mark.parametrize(
    ("run", "kind", "options"),
    [
        ("full", "accuracy", dict(reported=True)),
        ("full", "efficiency", dict(reported=True)),
        ("seeds", "accuracy", dict(models="vectornet,lstm*", columns="K1_ADE,K6_minFDE,input")),
        ("tiny", "accuracy", {}),
        ("tiny", "efficiency", {}),
    ],
)
def test_paper_table_compiles(tmp_path, run, kind, options):
    path = {"full": FULL_RUN, "seeds": SEEDS_RUN}.get(run) or tiny_run(tmp_path)
    table = paper(path, kind, "tex", **options)
    log = compile_tex(tmp_path, f"{run}-{kind}", table)
    assert MISSING_CHARACTER not in log  # the marks (~ ° ‡), ±, — all set


@pytest.mark.parametrize("kind", ["accuracy", "efficiency"])
def test_full_table_compiles(tmp_path, kind):
    run = load(FULL_RUN)
    full = accuracy_table(run, "tex", True) if kind == "accuracy" else None
    table = full or render_table(efficiency_table(run, True), "tex")
    assert MISSING_CHARACTER not in compile_tex(tmp_path, f"full-style-{kind}", table)
