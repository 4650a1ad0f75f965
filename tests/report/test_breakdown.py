"""The breakdown tables from made-up records: a row per model at its largest K, a column per
group with its scene count, the best per K in bold."""

from __future__ import annotations

from mpbench.report.breakdown import breakdown_table, breakdown_tables
from mpbench.report.layout import render_table
from mpbench.report.tables import render
from mpbench.run.records import Record, RunFile, RunHeader
from tests.report.helpers import balanced, md_rows


def _bd(model, metric, value, k, group, n, **fields):
    return Record(model, metric, value, k, "test", n, "breakdown", group=group, **fields)


def make_run(tmp_path) -> RunFile:
    header = RunHeader(data="synthetic", split="test", content_hash="abc", map="auto", settings={})
    run = RunFile(tmp_path / "run.json", header)
    recs = [Record(m, "ADE", 1.0, 1, "test", 10) for m in ("cv", "a", "b")]
    for m, fde in (("a", 2.0), ("b", 3.0)):
        recs += [
            _bd(m, "minFDE", fde, 6, "class=left", 4),
            _bd(m, "MR", 0.5, 6, "class=left", 4),
            _bd(m, "minFDE", fde + 1, 6, "class=straight", 6),
            _bd(m, "MR", 0.25, 6, "class=straight", 6),
            _bd(m, "minFDE", fde, 6, "agents=11-30", 10),
            _bd(m, "MR", 0.4, 6, "agents=11-30", 10),
        ]
    recs += [
        _bd("cv", "FDE", 9.0, 1, "class=left", 4),
        _bd("cv", "MR", 1.0, 1, "class=left", 4),
        _bd("cv", "FDE", 8.0, 1, "class=straight", 6),
        _bd("cv", "MR", 0.9, 1, "class=straight", 6),
    ]
    run.add(recs)
    return run


def test_rows_cells_and_groups_in_class_order(tmp_path):
    run = make_run(tmp_path)
    md = render_table(breakdown_table(run, 0), "md")
    rows = md_rows(md)
    assert rows[0] == ["Model", "error", "straight (n=6)", "left (n=4)"]
    by = {r[0]: r[1:] for r in rows[1:]}
    assert by["a"] == ["minFDE@6", "**3.00 (0.25)**", "**2.00 (0.50)**"]
    assert by["b"] == ["minFDE@6", "4.00 (0.25)", "3.00 (0.50)"]
    assert by["cv"] == ["FDE@1", "8.00 (0.90)", "9.00 (1.00)"]  # the only K=1 row: not bold
    assert "heading change under 30 degrees" in md


def test_agent_buckets_and_formats(tmp_path):
    run = make_run(tmp_path)
    rows = md_rows(render_table(breakdown_table(run, 1), "md"))
    assert rows[0] == ["Model", "error", "11-30 (n=10)"]
    assert {r[0]: r[2] for r in rows[1:]}["cv"] == "—"
    tex = "\n".join(render_table(t, "tex") for t in breakdown_tables(run))
    assert balanced(tex) and tex.count(r"\begin{table}") == 2
    csv = render_table(breakdown_table(run, 0), "csv").splitlines()
    assert csv[0] == (
        "source,model,k,straight fde,straight fde_std,straight mr,left fde,left fde_std,left mr"
    )
    assert "measured,cv,1,8.0,,0.9,9.0,,1.0" in csv


def test_a_row_of_seeds_shows_the_spread_of_its_fde(tmp_path):
    header = RunHeader(data="synthetic", split="test", content_hash="abc", map="auto", settings={})
    run = RunFile(tmp_path / "run.json", header)
    seeded = dict(std=0.25, n_seeds=3)
    run.add([
        Record("s", "ADE", 1.0, 6, "test", 10, **seeded),
        _bd("s", "minFDE", 2.0, 6, "class=left", 4, **seeded),
        _bd("s", "MR", 0.5, 6, "class=left", 4, **seeded),
        _bd("one", "minFDE", 3.0, 6, "class=left", 4, n_seeds=1),
        _bd("one", "MR", 0.5, 6, "class=left", 4),
    ])  # fmt: skip
    rows = md_rows(render_table(breakdown_table(run, 0), "md"))
    assert {r[0]: r[2] for r in rows[1:]} == {"s (3 seeds)": "**2.00 ± 0.25 (0.50)**",
                                              "one (1 seed)": "3.00 (0.50)"}  # fmt: skip
    assert "measured,s,6,2.0,0.25,0.5" in render_table(breakdown_table(run, 0), "csv")


def test_table_kind_breakdown(tmp_path):
    run = make_run(tmp_path)
    out = render(run.path, "breakdown")
    assert "Errors by trajectory class" in out and "Errors by agents in the scene" in out
