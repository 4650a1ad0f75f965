"""The cost tables, plots and paper check are rendered from records alone: made-up records in,
the right cells, blocks and files out."""

from __future__ import annotations

import dataclasses
import math

import pytest

from mpbench.core.task import AV1, AV2
from mpbench.report.cost_tables import efficiency_table, latency_table, latency_terms_table
from mpbench.report.layout import render_table
from mpbench.report.lookup import pick
from mpbench.report.paper_check import agents_matching, paper_check
from mpbench.report.plots import latency_plot, pareto_front, pareto_plot, title
from mpbench.run.records import Record, RunError, RunFile, RunHeader

NS = (1, 10, 100)


def _cost(model, metric, value, kind, **f):
    return Record(model, metric, value, None, "", 1, kind, **f)


def make_run(tmp_path) -> RunFile:
    header = RunHeader(
        data="synthetic", split="val", content_hash="abc", map="auto",
        settings={"cost": {"table_agents": 10}}, command="mpbench run --all",
    )  # fmt: skip
    run = RunFile(tmp_path / "run.json", header)
    recs = [Record("net", "ADE", 1.5, 1, "val", 500), Record("cv", "ADE", 3.0, 1, "val", 500)]
    recs += [
        _cost("net", "params", 120_000.0, "complexity"),
        _cost("cv", "params", 0, "complexity"),
    ]
    for n in NS:
        macs = 1e5 * n + 1e3 * n * n
        c = dict(n_agents=n)
        recs += [
            _cost("net", "macs", macs, "complexity", counter="fvcore", **c),
            _cost("net", "macs", macs / 20, "complexity", counter="fvcore-raw", **c),
            _cost("net", "coverage", 0.05, "complexity", counter="fvcore-raw", **c),
            _cost("net", "coverage", math.nan, "complexity", counter="torch-raw", **c),
            _cost("net", "macs", macs, "complexity", counter="torch-raw", **c),
            _cost("net", "gflops_paper_method", 0.5 * macs / 20 / 1e9, "complexity",
                  counter="fvcore-raw", **c),
        ]  # fmt: skip
        for runtime, ms in (("torch-eager", 0.5 + 0.01 * n), ("onnxruntime", 0.1 + 0.01 * n)):
            f = dict(runtime=runtime, threads=1, batch=1, **c)
            recs += [
                _cost("net", "latency_p50_ms", ms, "latency", **f),
                _cost("net", "latency_p90_ms", 1.2 * ms, "latency", **f),
                _cost("net", "floor_ms", macs * 2 / 100e9 * 1e3, "latency", **f),
            ]
        recs.append(
            _cost("cv", "latency_p50_ms", 0.02, "latency", runtime="predict", threads=1, batch=1,
                  **c)
        )  # fmt: skip
    f = dict(runtime="torch-eager", threads=1)
    recs += [
        _cost("net", "fit_c0_ms", 0.5, "latency", **f),
        _cost("net", "fit_c1_ms_per_agent", 0.01, "latency", **f),
        _cost("net", "fit_c2_ms_per_agent2", 0.0, "latency", **f),
        _cost("net", "fit_r2", 0.999, "latency", **f),
    ]
    run.records = recs
    weights = {"source": "shipped", "selected_on": "val", "trained_on": "synthetic"}
    run.models = {"net": {"input_kind": "Traj.", "weights": weights}, "cv": {"input_kind": "Traj."}}
    run.errors = [RunError("bad", None, "ONNX export failed", "latency")]
    run.details = {"latency": {"machine": {"gemm": {"best_gflops": 123.4}}}}
    return run


def test_pick_matches_fields_and_hides_nan(tmp_path):
    run = make_run(tmp_path)
    assert pick(run.records, "net", "macs", counter="fvcore", n_agents=10) == 1e6 + 1e5
    assert pick(run.records, "net", "coverage", counter="torch-raw", n_agents=10) is None
    assert pick(run.records, "net", "macs", counter="torch", n_agents=10) is None


def test_efficiency_table_cells_and_reported_block(tmp_path):
    run = make_run(tmp_path)
    t = efficiency_table(run)
    net = next(r for r in t.rows if r[0] == "net")
    assert net[2] == "0.1200" and net[3] == "1.50"  # params (M), ADE
    assert net[4] == "1.100" and net[5] == "0.0022"  # MACs (M), GFLOPs = 2 x MACs
    assert net[7] == "0.600" and net[8] == "0.200"  # eager and ORT p50 at N=10
    assert net[10] == "0.055 (5 %)"  # fvcore's default count and the share it sees
    assert net[12] == "—"  # thop: no count recorded
    cv = next(r for r in t.rows if r[0] == "cv")
    assert cv[4] == "—" and cv[9] == "0.020"  # no MACs for a numpy model; its predict p50
    assert any(r[0] == "Ours" and r[5] == "0.018" for r in t.reported)
    md = render_table(t, "md")
    assert md.index("| net") < md.index("*reported*") < md.index("| Ours")
    assert "not measured: bad failed (latency): ONNX export failed" in md
    assert not efficiency_table(run, reported=False).reported
    tex = render_table(t, "tex")
    assert r"\textit{reported:" in tex and tex.count(r"\toprule") == 1
    assert net[11] == "1.100 (share unknown)"
    csv = render_table(t, "csv").splitlines()
    assert csv[0].startswith("source,Model") and any(x.startswith("reported,Ours") for x in csv)
    assert csv[0].endswith(",session,git_sha,command")
    assert t.caption.startswith(
        "Efficiency, one scene of 10 agents (B = 1). AV1 task: 2 s observed, 3 s predicted. "
        "ADE (this run's accuracy suite) scored on synthetic, the synthetic world's generated "
        "val split (data abc). Learned models: net: shipped checkpoint, trained on synthetic, "
        "selected on val, the split scored here. MACs: "
    )


def test_latency_tables(tmp_path):
    run = make_run(tmp_path)
    t = latency_table(run)
    assert t.headers[3:] == ["N=1", "N=10", "N=100"]
    eager = next(r for r in t.rows if r[:2] == ["net", "torch-eager"])
    assert eager[3:] == ["0.51", "0.6", "1.5"]
    assert any(r[:2] == ["cv", "predict"] for r in t.rows)
    terms = latency_terms_table(run)
    row = next(r for r in terms.rows if r[:2] == ["net", "torch-eager"])
    assert row[3] == "0.500" and row[4] == "10" and row[6] == "0.999"
    assert "123.4 GFLOP/s" in terms.caption
    for caption in (t.caption, terms.caption):
        assert "AV1 task: 2 s observed, 3 s predicted. Models of the run scored on synthetic, " in (
            caption
        )


def test_unstable_cells_are_marked_with_a_footnote(tmp_path):
    run = make_run(tmp_path)
    assert not any("unstable" in n for n in latency_table(run).notes)  # none marked: no note
    f = dict(runtime="torch-eager", threads=1, batch=1, n_agents=10)
    run.records += [
        _cost("net", "latency_unstable", 1.0, "latency", **f),
        _cost("net", "latency_unstable", 0.0, "latency", **{**f, "n_agents": 100}),
    ]
    eager = next(r for r in latency_table(run).rows if r[:2] == ["net", "torch-eager"])
    assert eager[3:] == ["0.51", "0.6~", "1.5"]
    net = next(r for r in efficiency_table(run).rows if r[0] == "net")
    assert net[7] == "0.600~" and net[8] == "0.200"  # eager marked at N=10, ORT not
    for t in (latency_table(run), efficiency_table(run)):
        (note,) = [n for n in t.notes if n.startswith("~: unstable")]
        assert "above 0.25" in note and "1.5 times its 1-thread p50" in note
    assert efficiency_table(run).raw[0][7] == repr(0.6)  # the CSV keeps the number


def test_paper_check_and_matching_agents(tmp_path):
    assert agents_matching({1: 0.001, 10: 0.01, 100: 0.1}, 0.01) == pytest.approx(10)
    assert agents_matching({1: 0.001, 100: 0.1}, 0.01) == pytest.approx(10)
    assert agents_matching({1: 0.001, 10: 0.01}, 1.0) is None
    run = make_run(tmp_path)
    run.records = [
        dataclasses.replace(r, model="set_transformer_goals") if r.model == "net" else r
        for r in run.records
    ]
    run.header.task = AV2.to_json()
    md = paper_check(run)
    assert "Ours (published: 0.1 M parameters, ADE 1.74 m, 0.018 GFLOPs)" in md
    assert "This run: AV2 task: 5 s observed, 6 s predicted. Scored on synthetic, " in md
    assert "| set_transformer_goals | 0.1200 | 0.00003 | 0.00220 | 80.0x | 5 % |" in md
    assert "**Not like for like:** the published figures are for the AV1 task" in md
    run.header.task = AV1.to_json()
    assert "Not like for like" not in paper_check(run)


def test_pareto_front():
    pts = [("a", 1.0, 3.0), ("b", 2.0, 2.0), ("c", 3.0, 2.5), ("d", 0.5, 4.0)]
    assert [p[0] for p in pareto_front(pts)] == ["d", "a", "b"]


def test_plots_are_pngs(tmp_path):
    run = make_run(tmp_path)
    for plot, name in ((latency_plot, "latency.png"), (pareto_plot, "pareto.png")):
        path = plot(run, tmp_path / name)
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = title("Head", run, ["net"], "Scored on", inches=4)
    assert text.startswith("Head\nAV1 task: 2 s observed, 3 s") and "shipped" in text
    assert max(len(line) for line in text.splitlines()) <= 4 * 17
    empty = RunFile(tmp_path / "e.json", run.header)
    assert latency_plot(empty, tmp_path / "x.png") is None
    assert pareto_plot(empty, tmp_path / "y.png") is None


def test_a_cell_slower_than_a_larger_scene_is_marked_out_of_line(tmp_path):
    from mpbench.report.lookup import sweep_outliers

    f = dict(runtime="torch-eager", threads=1, batch=1)
    p50 = {1: 3.0, 2: 6.3, 4: 6.0, 8: 3.2, 10: 6.1, 16: 3.5, 32: 4.0}
    recs = [_cost("m", "latency_p50_ms", v, "latency", n_agents=n, **f) for n, v in p50.items()]
    assert sweep_outliers(recs) == {("m", "torch-eager", 1, 1, n) for n in (2, 4, 10)}
    run = make_run(tmp_path)
    run.records = [*recs, *[r for r in run.records if r.kind != "latency"]]
    t = latency_table(run)
    row = next(r for r in t.rows if r[0] == "m")
    assert row[3:] == ["3", "6.3~", "6~", "3.2", "6.1~", "3.5", "4"]
    assert any("larger scene of the agent sweep" in n for n in t.notes)
