"""Rows written by different invocations show their own git sha, and notes give each session's
command: in the accuracy table (md, tex, csv) and the cost tables, from a run file made here by
two sessions."""

from __future__ import annotations

import csv
import dataclasses
import io
import json

from mpbench.report.accuracy import accuracy_table
from mpbench.report.cost_tables import efficiency_table, latency_table
from mpbench.report.layout import render_table
from mpbench.report.sessions import HEADER, provenance, row_sessions
from mpbench.run.record_rows import record_dicts
from mpbench.run.records import Record, RunFile, RunHeader
from tests.report.helpers import balanced, columns, md_rows, tex_rows

FIRST = dict(command="mpbench run --model a_net", git_sha="1111111aaaaaaaaa", git_dirty=False)
SECOND = dict(command="mpbench score --name b_net", git_sha="2222222bbbbbbbbb", git_dirty=True)


def header(**env) -> RunHeader:
    return RunHeader(data="synthetic", split="test", content_hash="c" * 16, map="auto",
                     settings={"cost": {"table_agents": 4}}, **env)  # fmt: skip


def scored(model: str, ade: float) -> list[Record]:
    return [
        Record(model, "ADE", ade, 1, "test", 9),
        Record(model, "minFDE", 2 * ade, 6, "test", 9, min_criterion="fde"),
        Record(model, "params", 1e5, None, "", 1, "complexity"),
        Record(model, "macs", 2e6, None, "", 1, "complexity", n_agents=4, counter="fvcore"),
        Record(model, "latency_p50_ms", ade, None, "", 1, "latency", n_agents=4,
               runtime="torch-eager", threads=1, batch=1),
    ]  # fmt: skip


def two_sessions(tmp_path) -> RunFile:
    RunFile.open(tmp_path, header(**FIRST)).add(scored("a_net", 1.0), {"a_net": {}})
    RunFile.open(tmp_path, header(**SECOND)).add(scored("b_net", 2.0), {"b_net": {}})
    return RunFile.load(tmp_path)


def test_rows_of_two_sessions_in_the_accuracy_table(tmp_path):
    run = two_sessions(tmp_path)
    assert [r.session for r in run.records] == [0] * 5 + [1] * 5
    md = accuracy_table(run, "md")
    head, *rows = md_rows(md)
    assert head[-1] == HEADER
    assert {r[0]: r[-1] for r in rows} == {"a_net": "1111111 (0)", "b_net": "2222222-dirty (1)"}
    assert "- session 0 (git 1111111, " in md and "`mpbench run --model a_net`" in md
    assert "- session 1 (git 2222222-dirty, " in md and "`mpbench score --name b_net`" in md
    tex = accuracy_table(run, "tex", reported=True)
    assert balanced(tex) and {columns(r) for r in tex_rows(tex)} == {9}
    assert r"a\_net & " in tex and "& 1111111 (0) \\\\" in tex
    assert r"session 1 (git 2222222-dirty, " in tex
    assert r"\texttt{mpbench score --name b\_net}\par" in tex  # the command, under the tabular
    got = list(csv.DictReader(io.StringIO(accuracy_table(run, "csv", reported=True))))
    assert [(r["model"], r["session"], r["git_sha"]) for r in got[:2]] == [
        ("a_net", "0", FIRST["git_sha"]),
        ("b_net", "1", SECOND["git_sha"]),
    ]
    assert got[1]["command"] == SECOND["command"] and got[2]["session"] == ""  # reported row


def test_rows_of_two_sessions_in_the_cost_tables(tmp_path):
    run = two_sessions(tmp_path)
    eff = efficiency_table(run)
    assert eff.headers[-1] == HEADER and [r[-1] for r in eff.rows] == [
        "1111111 (0)",
        "2222222-dirty (1)",
    ]
    assert all(len(r) == len(eff.headers) for r in eff.reported)
    md = render_table(eff, "md")
    assert "session 1 (git 2222222-dirty" in md and "`mpbench score --name b_net`" in md
    tex = render_table(eff, "tex")
    assert balanced(tex) and len({columns(r) for r in tex_rows(tex) if "multicolumn" not in r}) == 1
    rows = list(csv.DictReader(io.StringIO(render_table(eff, "csv"))))
    assert [(r["Model"], r["session"]) for r in rows if r["source"] == "measured"] == [
        ("a_net", "0"),
        ("b_net", "1"),
    ]
    lat = latency_table(run)
    assert [r[-1] for r in lat.rows] == ["1111111 (0)", "2222222-dirty (1)"]


def test_one_session_shows_only_the_header(tmp_path):
    RunFile.open(tmp_path, header(**FIRST)).add(scored("a_net", 1.0) + scored("c", 3.0))
    run = RunFile.load(tmp_path)
    md = accuracy_table(run, "md")
    assert HEADER not in md and "session" not in md
    assert HEADER not in efficiency_table(run).headers
    later = RunFile(run.path, run.header, [dataclasses.replace(r, session=1) for r in run.records],
                    sessions=[{}, {"command": "mpbench run --again", "git_sha": None}])  # fmt: skip
    md = accuracy_table(later, "md")
    assert (
        HEADER not in md and "- every row from session 1 (git no git): `mpbench run --again`" in md
    )


def test_records_without_a_session_are_session_zero(tmp_path):
    run = two_sessions(tmp_path)
    d = json.loads(run.path.read_text())
    d["schema"], d["records"] = 1, record_dicts(d)  # as schema 1 wrote it, before sessions
    for r in d["records"]:
        r.pop("session", None)
    run.path.write_text(json.dumps(d))
    old = RunFile.load(tmp_path)
    assert row_sessions(old.records, "b_net", ("accuracy",)) == (0,)
    assert HEADER not in accuracy_table(old, "md")
    assert provenance(old, [(0,), (3,)]) == (
        ["1111111 (0)", "not in the file (3)"],
        [
            f"session 0 (git 1111111, {old.sessions[0]['started']}): `mpbench run --model a_net`",
            "session 3: not among the file's 2 sessions",
        ],
    )


def test_rows_of_two_sessions_in_the_paper_table2(tmp_path):
    from mpbench.report.table2 import table2

    RunFile.open(tmp_path, header(**FIRST)).add(scored("vectornet", 1.0), {"vectornet": {}})
    RunFile.open(tmp_path, header(**SECOND)).add(scored("lstm_mhsa", 2.0), {"lstm_mhsa": {}})
    t = table2(RunFile.load(tmp_path))
    by_model = {r[1]: r[-1] for r in t.rows}
    assert t.headers[-1] == HEADER
    assert by_model["vectornet"] == "1111111 (0)" and by_model["lstm_mhsa"] == "2222222-dirty (1)"
    assert by_model["home"] == ""  # not measured in this file
    assert all(len(r) == len(t.headers) for r in t.reported)
    assert any("`mpbench score --name b_net`" in n for n in t.notes)
