"""`mpbench table --style paper`: rows and columns chosen, a short caption, provenance in
comments, and every mark of the full table that applies kept as a footnote line."""

from __future__ import annotations

import re
from functools import cache
from pathlib import Path

import pytest

from mpbench.core.errors import MpbenchError
from mpbench.core.task import AV1
from mpbench.report import sessions
from mpbench.report.accuracy import accuracy_table
from mpbench.report.cost_tables import efficiency_table
from mpbench.report.layout import render_table
from mpbench.report.paper_notes import Ask
from mpbench.report.paper_tables import paper_table
from mpbench.report.tables import render
from mpbench.run.records import Record, RunError, RunFile, RunHeader
from tests.report.helpers import balanced, columns, md_rows, tex_rows

RESULTS = Path(__file__).resolve().parents[2] / "results"
SEEDS_RUN = RESULTS / "av1_sample"  #: accuracy of 3-seed means, one session
FULL_RUN = RESULTS / "synthetic_default"  #: every suite, one session
#: accuracy by two sessions: the baselines, then the learned models
TWO_SESSIONS = RESULTS / "av2_scenarios"
MODELS2 = ("vectornet", "constant_velocity")  #: of its second and first session


@cache
def load(path: Path) -> RunFile:
    """A committed run, read once (the full one takes most of a second)."""
    return RunFile.load(path)


def paper(path: Path, kind: str = "accuracy", fmt: str = "md", **kw) -> str:
    """`mpbench table PATH --style paper` of a committed run (read once), or of a tiny one."""
    run = load(path) if path.parent == RESULTS else RunFile.load(path)
    return paper_table(run, Ask(path, kind, fmt, **kw))


def tiny_run(folder: Path, criterion: str = "fde") -> Path:
    """A run of `m` (6 modes, renormalised scenes, a re-measured, a fell-back and an unstable
    timing), `m2` (3 modes), which failed on a scene, and `m3`, which failed with no row."""
    header = RunHeader(data="synthetic", split="test", content_hash="ab" * 20, map="auto",
                       settings={"min_criterion": criterion}, command="mpbench run --all",
                       git_sha="1234567" * 5 + "89ab4")  # fmt: skip
    run = RunFile.open(folder, header)
    lat = dict(kind="latency", n_agents=10, threads=1, batch=1)
    run.add(
        [Record("m", "ADE", 1.0, 1, "test", 5), Record("m", "minFDE", 2.0, 6, "test", 5),
         Record("m", "renormalised_scenes", 2.0, None, "test", 5),
         Record("m", "params", 1.5e6, None, "", 1, "complexity"),
         Record("m", "macs", 3e6, None, "", 1, "complexity", n_agents=10, counter="fvcore"),
         Record("m", "latency_p50_ms", 1.25, None, "", 1, runtime="torch-eager", **lat),
         Record("m", "latency_attempts", 2, None, "", 1, runtime="torch-eager", **lat),
         Record("m", "latency_p50_ms", 0.5, None, "", 1, runtime="onnxruntime", **lat),
         Record("m", "latency_fell_back", 1, None, "", 1, runtime="onnxruntime", **lat),
         Record("m", "latency_p50_ms", 2.5, None, "", 1, runtime="predict", **lat),
         Record("m", "latency_unstable", 1, None, "", 1, runtime="predict", **lat)],
        model_meta={"m": {"modes": 6, "qualname": "plug.m", "input_kind": "Traj."}},
        details={"latency": {"m": {"runtimes": {"onnxruntime": {"onnx_shapes": "static"}}}}},
    )  # fmt: skip
    run.add([Record("m2", "ADE", 1.5, 1, "test", 5)], model_meta={"m2": {"modes": 3}})
    run.add_error(RunError("m2", "s7", "NaN in its output", "accuracy"))
    run.add_error(RunError("m3", None, "it raised", "accuracy"))
    return folder / "run.json"


def comment(md: str) -> str:
    """The HTML comment a Markdown paper table opens with."""
    assert md.startswith("<!--\n"), md[:80]
    return md[: md.index("-->")]


def test_accuracy_rows_and_columns_chosen_in_order():
    md = paper(SEEDS_RUN, models="lstm*,baselines.vectornet", columns="k1_ade,K=6 minFDE (m)")
    rows = md_rows(md)
    assert rows[0] == ["Model", "K=1 ADE (m)", "K=6 minFDE (m)"]
    full = {r[0].partition(" (")[0]: r for r in md_rows(accuracy_table(load(SEEDS_RUN)))}
    order = [m for m in full if m.startswith("lstm")] + ["vectornet"]  # patterns, then rows
    assert [r[0] for r in rows[1:]] == [full[m][0] for m in order] and len(order) == 3
    head = full["Model"]
    for r in rows[1:]:  # the full table's own cells (bold among the rows shown)
        row = full[r[0].partition(" (")[0]]
        assert r[1].strip("*") == row[head.index("K=1 ADE (m)")].strip("*")
        assert r[2].strip("*") == row[head.index("K=6 minFDE (m)")].strip("*")
    ade = [float(r[1].strip("*").split(" ±")[0]) for r in rows[1:]]
    assert [r[1].startswith("**") for r in rows[1:]] == [a == min(ade) for a in ade]
    caption = next(ln for ln in md.splitlines() if ln.startswith("Table: "))
    assert caption.count(". ") == 0 and caption.endswith(".")  # one sentence
    assert "3 training seeds, ± their standard deviation" in caption and "K=6:" in caption
    assert "— : models lstm_mhsa, lstm_mhsa_goals have 1 mode, fewer than K = 6" in md
    assert "git (session)" not in md


def test_provenance_in_comments_not_columns():
    run = load(TWO_SESSIONS)
    md = paper(TWO_SESSIONS, models="vectornet,constant_velocity")
    note = comment(md)
    assert run.header.content_hash in note
    assert len({sessions.row_sessions(run.records, m, ("accuracy",)) for m in MODELS2}) == 2
    for m in MODELS2:
        (i,) = sessions.row_sessions(run.records, m, ("accuracy",))
        s = run.sessions[i]
        assert f"git {s['git_sha']}" in note and s["command"] in note
        assert re.search(rf"session {i} wrote: [^\n]*\b{m}\b", note)
    assert "rendered by: mpbench table" in note and "--models vectornet,constant_velocity" in note
    tex = paper(TWO_SESSIONS, fmt="tex", models="vectornet,constant_velocity")
    top = tex[: tex.index(r"\begin{table}")].splitlines()
    assert top and all(ln.startswith("% ") for ln in top)
    assert any(run.header.content_hash in ln for ln in top)
    body = tex[tex.index(r"\begin{table}") :]
    assert run.sessions[0]["git_sha"][:7] not in body and "%" not in body.replace(r"\%", "")
    assert balanced(tex) and r"\toprule" in tex and r"\bottomrule" in tex
    rows = tex_rows(body)
    assert len({columns(r) for r in rows if r"\multicolumn" not in r}) == 1


def test_efficiency_marks_survive_as_footnotes(tmp_path):
    full = render_table(efficiency_table(load(FULL_RUN)), "md")
    row = next(r for r in md_rows(full) if r[0] == "nearest_neighbour_map")
    cell = row[md_rows(full)[0].index("predict p50 (ms)")]
    md = paper(FULL_RUN, "efficiency", models="nearest_neighbour_map", columns="predict p50 (ms)")
    assert md_rows(md)[1] == ["nearest_neighbour_map", cell]
    assert ("- ~: unstable timing, not to be quoted" in md) == cell.endswith("~")
    quiet = paper(FULL_RUN, "efficiency", models="nearest_neighbour_map", columns="Params (M)")
    bank = next(n for n in full.splitlines() if n.startswith("- nearest_neighbour_map: no param"))
    assert "~" not in quiet and bank in quiet
    file = tiny_run(tmp_path)
    md = paper(file, "efficiency", columns="eager p50 (ms),ORT p50 (ms),predict p50 (ms)")
    assert md_rows(md)[1] == ["m", "1.250°", "0.500‡", "2.500~"]
    for mark in ("- °: re-measured", "- ‡: torch.compile fell back", "- ~: unstable timing"):
        assert mark in md
    assert "static shapes, one graph per agent count (--onnx-shapes static): ORT of m" in md
    assert "static shapes" not in paper(file, "efficiency", columns="eager p50 (ms)")
    tex = paper(file, "efficiency", "tex", reported=True)
    assert r"\textit{reported}" in tex and "Table 2" in tex


def test_accuracy_notes_of_the_rows_shown(tmp_path):
    file = tiny_run(tmp_path)
    md = paper(file)
    assert "renormalised: m 2 of 5 scenes" in md
    assert "— : model m2 has 3 modes, fewer than K = 6" in md
    assert "not measured: m2 failed on scene s7: NaN in its output" in md
    assert "— : K=1 FDE, K=6 minADE, K=6 MR, K=6 brier-minFDE not measured for m\n" in md
    assert "not measured: m3 failed: it raised" in md
    only = paper(file, models="plug.*,m3", columns="K1_ADE")
    assert "m2" not in only and "renormalised: m 2 of 5" in only and "m3 failed" in only
    assert [r[0] for r in md_rows(only)] == ["Model", "m"]
    assert "git 1234567" in comment(only)


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        (dict(columns="K1_ADE,speed"), "--columns 'speed': not a column of the accuracy table"),
        (dict(models="nothing*"), "--models 'nothing*': matches no row of the table (rows: m, m2)"),
        (dict(models=" , "), "--models: give one or more patterns"),
        (dict(models="m3"), "--models 'm3': matches only models that failed (m3), no row"),
        (dict(columns=","), "--columns: give one or more column names"),
        (dict(kind="latency"), "--style paper: for --kind accuracy or efficiency, not 'latency'"),
        (dict(fmt="csv"), "--format 'csv' with --style paper: choose md or tex"),
    ],
)
def test_paper_errors(tmp_path, kw, message):
    file = tiny_run(tmp_path)
    with pytest.raises(MpbenchError, match=re.escape(message)) as e:
        render(file, kw.pop("kind", "accuracy"), kw.pop("fmt", "md"), style="paper", **kw)
    assert "\n" not in str(e.value)


def test_error_lists_the_valid_columns_and_full_style_refuses_choices(tmp_path):
    file = tiny_run(tmp_path)
    with pytest.raises(MpbenchError) as e:
        paper(file, "efficiency", columns="MACs (M)")
    assert "Params (M); ADE K=1 (m); MACs (M), N=10; GFLOPs, N=10" in str(e.value)
    cut = paper(file, "efficiency", columns="macs (m), n=10,GFLOPs, N=10")  # commas in names
    assert md_rows(cut)[0] == ["Model", "MACs (M)", "GFLOPs"]
    with pytest.raises(MpbenchError, match="--models chooses rows and columns of --style paper"):
        render(file, models="m")
    with pytest.raises(MpbenchError, match="--style 'journal'"):
        render(file, style="journal")


def test_an_unofficial_best_mode_is_said_in_the_caption(tmp_path):
    official = paper(tiny_run(tmp_path / "fde"), columns="K6_minFDE")
    caption = next(ln for ln in official.splitlines() if ln.startswith("Table: "))
    assert "K=6: the best of the 6 most probable modes by final error;" in caption
    assert "official" not in caption
    md = paper(tiny_run(tmp_path / "ade", "ade"), columns="K6_minFDE")
    assert "by average error (--min-criterion ade, not the official rule)" in md


def test_columns_at_every_k_of_the_run(tmp_path):
    """A run scored at --k 1,3,6: the paper table takes its K=3 columns as the full one does,
    and a 3-mode model's K=6 cell is explained by the full table's own note."""
    task = AV1.with_ks((1, 3, 6)).to_json()
    header = RunHeader(data="synthetic", split="test", content_hash="cd" * 20, map="auto",
                       settings={}, task=task)  # fmt: skip
    run = RunFile.open(tmp_path, header)
    run.add([Record("m3", "minFDE", 2.5, 3, "test", 4), Record("m3", "ADE", 1.5, 1, "test", 4)],
            model_meta={"m3": {"modes": 3}})  # fmt: skip
    run.add([Record("m6", "minFDE", 2.0, 3, "test", 4), Record("m6", "minFDE", 1.5, 6, "test", 4)],
            model_meta={"m6": {"modes": 6}})  # fmt: skip
    md = paper(tmp_path / "run.json", columns="K3_minFDE,K6_minFDE")
    assert md_rows(md) == [
        ["Model", "K=3 minFDE (m)", "K=6 minFDE (m)"],
        ["m3", "2.50", "—"],
        ["m6", "**2.00**", "1.50"],
    ]
    assert "K=3: the best of the 3 most probable modes" in md
    assert "— : model m3 has 3 modes, fewer than K = 6" in md and "not measured" not in md
    tex = paper(tmp_path / "run.json", fmt="tex")
    assert r"\multicolumn{4}{c}{K=3}" in tex and r"\cmidrule(lr){5-8}" in tex
