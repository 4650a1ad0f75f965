"""Accuracy tables from records: bold best per column, LaTeX that parses (and compiles, where a
TeX engine is installed), CSV, the paper's reported rows kept apart, and captions saying what
was measured."""

from __future__ import annotations

import csv
import io
import re
import shutil
import subprocess

import pytest

from mpbench.core.errors import MpbenchError
from mpbench.report.accuracy import accuracy_table
from mpbench.report.layout import tex_escape
from mpbench.report.paper import REPORTED_LABEL, REPORTED_ROWS
from mpbench.run.records import Record, RunError, RunFile, RunHeader
from tests.report.helpers import balanced, columns, md_rows, tex_rows

ODD = "my_model & 100% #1 {x} ~^\\$"
ODD_TEX = r"my\_model \& 100\% \#1 \{x\} \textasciitilde{}\textasciicircum{}\textbackslash{}\$"
K6 = ("minADE", "minFDE", "MR", "brier-minFDE")


def recs(model: str, k1: tuple, k6: tuple | None = None, crit: str = "fde") -> list[Record]:
    out = [Record(model, m, v, 1, "val", 40) for m, v in zip(("ADE", "FDE"), k1, strict=True)]
    out.append(Record(model, "predict_s", 0.01, None, "val", 40))
    for m, v in zip(K6, k6 or (), strict=False):
        out.append(Record(model, m, v, 6, "val", 40, min_criterion=crit))
    return out


def make_run(tmp_path, crit: str = "fde", errors=()) -> RunFile:
    header = RunHeader(
        data="av1:/data/my_sample~1.tar.xz",
        split="val",
        content_hash="0123456789abcdef",
        map="none",
        settings={"miss_threshold_m": 2.0, "p_floor": 0.05, "min_criterion": crit},
        n_scenes=40,
    )
    run = RunFile.open(tmp_path, header)
    meta = {"input_kind": "Traj."}
    run.add(recs("cv", (3.5, 7.9)), {"cv": meta})
    run.add(recs(ODD, (2.0, 4.0), (1.0, 2.0, 0.3, 2.5), crit), {ODD: {"input_kind": None}})
    run.add(recs("third", (2.5, 3.9), (1.2, 1.9, 0.3, 2.6), crit), {"third": meta})
    for e in errors:
        run.add_error(e)
    return run


def test_markdown_bold_best_per_column(tmp_path):
    md = accuracy_table(make_run(tmp_path), "md")
    header, *rows = md_rows(md)
    assert header[:4] == ["Model", "Input", "K=1 ADE (m)", "K=1 FDE (m)"]
    assert header[4:] == ["K=6 minADE (m)", "K=6 minFDE (m)", "K=6 MR", "K=6 brier-minFDE"]
    table = {r[0]: r[1:] for r in rows}
    assert table["cv"] == ["Traj.", "3.50", "7.90", "—", "—", "—", "—"]
    assert table[ODD] == ["—", "**2.00**", "4.00", "**1.00**", "2.00", "**0.30**", "**2.50**"]
    assert table["third"] == ["Traj.", "2.50", "**3.90**", "1.20", "**1.90**", "**0.30**", "2.60"]
    first = md.splitlines()[0]
    assert first.startswith("Accuracy. AV1 task: 2 s observed, 3 s predicted. Scored on ")
    assert (
        "av1:/data/my_sample~1.tar.xz, the val part of mpbench's 80/10/10 hash split "
        "(n = 40 scenes, data 0123456789ab); maps none."
    ) in first
    assert "minimum FDE (the official Argoverse rule)" in md


def test_single_value_not_bolded(tmp_path):
    run = RunFile.open(tmp_path, make_run(tmp_path / "x").header)
    run.add(recs("only", (1.0, 2.0)))
    assert "**" not in accuracy_table(run, "md")


@pytest.mark.parametrize("reported", [False, True])
def test_latex_parses(tmp_path, reported):
    tex = accuracy_table(make_run(tmp_path), "tex", reported=reported)
    assert balanced(tex)
    for rule in (r"\toprule", r"\midrule", r"\bottomrule"):
        assert rule in tex
    assert tex.index(r"\toprule") < tex.index(r"\midrule") < tex.index(r"\bottomrule")
    rows = tex_rows(tex)
    assert len(rows) == 2 + 3 + (1 + len(REPORTED_ROWS) if reported else 0)
    assert {columns(r) for r in rows} == {8}
    body = tex[tex.index(r"\begin{tabular}") :]
    assert ODD_TEX in body and ODD not in body
    assert r"\textbf{2.00}" in tex and r"\textbf{3.90}" in tex
    assert tex.count(r"\textbf") == 7
    caption = re.search(r"\\caption\{(.*)\}\n", tex).group(1)
    assert r"my\_sample\textasciitilde{}1" in caption


@pytest.mark.skipif(shutil.which("pdflatex") is None, reason="no pdflatex installed")
def test_latex_compiles(tmp_path):
    tex = accuracy_table(make_run(tmp_path / "run"), "tex", reported=True)
    doc = (
        "\\documentclass{article}\n\\usepackage{booktabs}\n\\begin{document}\n"
        f"{tex}\\end{{document}}\n"
    )
    (tmp_path / "t.tex").write_text(doc)
    out = subprocess.run(
        ["pdflatex", "-interaction=nonstopmode", "-halt-on-error", "t.tex"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stdout[-3000:]
    assert (tmp_path / "t.pdf").stat().st_size > 0


def test_reported_rows_separate_and_marked(tmp_path):
    run = make_run(tmp_path)
    plain = accuracy_table(run, "md")
    md = accuracy_table(run, "md", reported=True)
    assert md.startswith(plain.rstrip("\n"))  # the measured block is unchanged
    tail = md[len(plain) :]
    assert REPORTED_LABEL in tail and "**" not in tail.split(REPORTED_LABEL, 1)[1]
    reported = {r[0]: r[1:] for r in md_rows(tail)[1:]}
    assert reported["Constant Velocity"][:3] == ["—", "3.53", "7.89"]
    assert reported["State-of-the-art (top-10)"][1] == "1.57 ± 0.06"
    assert "Constant Velocity" not in plain
    tex = accuracy_table(run, "tex", reported=True)
    label = tex.index(tex_escape(REPORTED_LABEL))
    assert r"\textbf" not in tex[label:]
    assert tex.rfind(r"\midrule", 0, label) > tex.index("third")  # after every measured row


def test_csv(tmp_path):
    rows = list(csv.DictReader(io.StringIO(accuracy_table(make_run(tmp_path), "csv", True))))
    measured = [r for r in rows if r["source"] == "measured"]
    assert [r["model"] for r in measured] == ["cv", ODD, "third"]
    assert measured[1]["K1_ADE"] == "2.0" and measured[0]["K6_minADE"] == ""
    assert measured[2]["K6_brier-minFDE"] == "2.6" and measured[2]["n"] == "40"
    rep = [r for r in rows if r["source"] == "reported"]
    assert len(rep) == len(REPORTED_ROWS) and "Table 1" in rep[0]["note"]
    assert len(measured) + len(rep) == len(rows)


def test_renormalised_scenes_in_caption(tmp_path):
    """The caption counts the renormalised scenes from the `renormalised_scenes` records alone
    (a model counting none, or without the record, is not named), the mean over seeds marked;
    Markdown, LaTeX and the CSV's note; no record counting any: no sentence."""
    run = make_run(tmp_path)
    assert "renormalised:" not in accuracy_table(run, "md").splitlines()[0]
    run.add([Record("cv", "renormalised_scenes", 3.0, None, "val", 40)])
    run.add([Record("third", "renormalised_scenes", 0.0, None, "val", 40)])
    seeds = Record(ODD, "renormalised_scenes", 2.5, None, "val", 40, std=0.7, n_seeds=2)
    run.add([seeds])
    caption = accuracy_table(run, "md").splitlines()[0]
    tail = "by more than 0.001 were scored renormalised: cv 3 of 40 scenes, "
    assert tail in caption and "(mean of 2 seeds) of 40 scenes." in caption
    assert "third" not in caption
    assert "cv 3 of 40 scenes" in accuracy_table(run, "tex")
    rows = {r["model"]: r for r in csv.DictReader(io.StringIO(accuracy_table(run, "csv")))}
    assert rows["cv"]["note"] == "scored renormalised: 3 of 40 scenes"
    assert rows["third"]["note"] == ""


def test_unofficial_criterion_in_header(tmp_path):
    run = make_run(tmp_path, crit="ade")
    header = md_rows(accuracy_table(run, "md"))[0]
    assert all("unofficial" in h for h in header[4:]) and "unofficial" not in header[2]
    assert "NOT the official Argoverse rule" in accuracy_table(run, "md")
    tex = accuracy_table(run, "tex")
    assert r"\multicolumn{4}{c}{K=6, best by ade (unofficial)}" in tex


def test_errors_listed(tmp_path):
    run = make_run(tmp_path, errors=[RunError("bad", "scene-7", "RuntimeError: boom")])
    md = accuracy_table(run, "md")
    assert "not scored: bad failed on scene scene-7: RuntimeError: boom" in md
    tex = accuracy_table(run, "tex")
    notes = tex[tex.index(r"\end{tabular}") : tex.index(r"\end{table}")]
    assert r"not scored: bad failed on scene scene-7: RuntimeError: boom\par" in notes


def test_bare_records(tmp_path):
    records = make_run(tmp_path).records
    md = accuracy_table(records, "md")
    assert md.startswith("Accuracy on split val, n = 40 scenes.") and "| third " in md
    assert "task" not in md.splitlines()[0]
    with pytest.raises(MpbenchError, match="--format 'html'"):
        accuracy_table(records, "html")


def test_paper_rows():
    assert len(REPORTED_ROWS) == 20
    cv = REPORTED_ROWS[0]
    assert (cv.model, cv.ade, cv.fde, cv.min_ade) == ("Constant Velocity", 3.53, 7.89, None)
    ours = REPORTED_ROWS[-1]
    assert ours.input_kind == "Map* + Traj." and (ours.min_ade, ours.min_fde) == (0.92, 1.40)
