"""`python -m mpbench.bench.paper_table2` on a tiny setting: a few of the table's models, the
quick agent sweep, latency on torch eager only (or none), and the files it writes."""

from __future__ import annotations

import pytest

from mpbench.bench.paper_table2 import PAPER_SCENE_AGENTS, main, run_table2
from mpbench.report.table2 import SYSTEMS, table2_models
from mpbench.run.records import RunFile

MODELS = ["gohome", "set_transformer_goals", "vectornet"]
DATA = "synthetic:scenes=20,seed=4"


@pytest.fixture(scope="module")
def counted(tmp_path_factory):
    out = tmp_path_factory.mktemp("table2")
    run_table2(out, latency=False, quick=True, data=DATA, models=MODELS)
    return out


def test_the_table_covers_every_published_row():
    from mpbench.models.registry import list_models
    from mpbench.report.paper import REPORTED_EFFICIENCY

    assert set(SYSTEMS) == {r.model for r in REPORTED_EFFICIENCY}
    assert set(table2_models()) <= set(list_models())
    assert set(list_models(family="reference")) <= set(table2_models())


def test_counts_only_writes_the_table_and_the_paper_check(counted):
    for name in ("run.json", "table2.md", "table2.tex", "table2.csv", "paper-check.md"):
        assert (counted / name).exists(), name
    run = RunFile.load(counted / "run.json")
    assert run.header.settings["cost"]["table_agents"] == PAPER_SCENE_AGENTS
    assert not [r for r in run.records if r.kind == "latency"]
    md = (counted / "table2.md").read_text()
    assert f"N = {PAPER_SCENE_AGENTS}" in md and "*reported*" in md
    rows = (counted / "table2.csv").read_text().splitlines()
    assert any(r.startswith("measured,GOHOME,gohome,0.2004,") for r in rows)
    assert "reported,GOHOME,,0.4,0.09,,,,,,," in rows  # session, git_sha, command: empty
    assert "†" in md  # gohome's parameters are flagged, with the note
    assert "Latency not measured" in md
    assert "Command" in md or "command" in md
    check = (counted / "paper-check.md").read_text()
    assert "re-ranked by measured cost" in check and "published order by FLOPs" in check
    assert "| set_transformer_paper | — | — | — | — |" in check and "—x" not in check  # unmeasured


def test_a_cell_not_measured_says_why(counted):
    """A runtime the suite refused to time (its outputs off eager's) is an empty cell whose
    note names the model and the reason, as in the efficiency table."""
    from mpbench.report.layout import render_table
    from mpbench.report.table2 import table2
    from mpbench.run.records import RunError

    run = RunFile.load(counted / "run.json")
    why = "onnxruntime not timed: onnxruntime differs from torch eager by 0.5 of its outputs' scale"
    run.errors.append(RunError("gohome", None, why, "latency"))
    md = render_table(table2(run), "md")
    assert f"- not measured: gohome failed (latency): {why}" in md


def test_latency_on_one_runtime(tmp_path):
    run = run_table2(
        tmp_path, quick=True, runtimes=["torch-eager"], data=DATA, models=["set_transformer"]
    )
    assert not run.errors
    md = (tmp_path / "table2.md").read_text()
    assert "torch-eager p50 (ms)" in md and "Latency not measured" not in md
    assert (tmp_path / "latency.md").exists()


def test_a_bad_runtime_is_a_one_line_error(tmp_path, capsys):
    assert main(["--out", str(tmp_path), "--runtime", "no-such", "--no-latency"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("mpbench:") and "no-such" in err and len(err.splitlines()) == 1
