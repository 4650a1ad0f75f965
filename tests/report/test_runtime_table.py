"""The efficiency table's runtime block, from made-up records: p50, speed-up over eager,
preparation and recompile seconds, exactness, and the accuracy change of non-exact runtimes in
the metric of the model's K; and the latency table and plot with every runtime."""

from __future__ import annotations

from mpbench.report.cost_tables import latency_table
from mpbench.report.layout import render_table
from mpbench.report.plots import latency_plot
from mpbench.report.runtime_table import runtimes_table
from mpbench.run.records import Record, RunFile, RunHeader

P50 = {"torch-eager": 2.0, "torch-compile": 1.0, "onnxruntime": 0.5, "torch-int8": 0.8}
EXACT = {"torch-eager": True, "torch-compile": True, "onnxruntime": True, "torch-int8": False}


def _rec(model, metric, value, kind="latency", **f):
    return Record(model, metric, value, f.pop("k", None), "", 1, kind, **f)


def make_run(tmp_path) -> RunFile:
    header = RunHeader(data="synthetic", split="test", content_hash="abc", map="auto",
                       settings={"cost": {"table_agents": 10}}, command="mpbench run")  # fmt: skip
    run = RunFile(tmp_path / "run.json", header)
    recs = []
    for model, scale in (("six", 1.0), ("one", 3.0)):
        for rt, ms in P50.items():
            for n in (1, 10, 100):
                f = dict(runtime=rt, threads=1, batch=1, n_agents=n)
                recs.append(_rec(model, "latency_p50_ms", scale * ms * (1 + n / 100), **f))
            recs.append(
                _rec(model, "prepare_s", 10.0 if rt == "torch-compile" else 0.5, runtime=rt)
            )
        recs.append(_rec(model, "recompile_s", 4.0, runtime="torch-compile"))
    recs += [
        _rec("six", "minFDE", 1.25, "accuracy", k=6),
        _rec("six", "FDE", 3.0, "accuracy", k=1),
        _rec("six@torch-int8", "minFDE", 1.5, "accuracy", k=6),
        _rec("six@torch-int8", "FDE", 2.0, "accuracy", k=1),
        _rec("one", "FDE", 2.0, "accuracy", k=1),
        _rec("one@torch-int8", "FDE", 1.875, "accuracy", k=1),
    ]
    run.records = recs
    run.models = {"six": {"modes": 6}, "one": {"modes": 1}}
    runtimes = {rt: {"exact": e} for rt, e in EXACT.items()}
    run.details = {"latency": {"six": {"runtimes": runtimes}, "one": {"runtimes": runtimes}}}
    return run


def _rows(table) -> dict:
    return {(r[0], r[1]): dict(zip(table.headers, r, strict=False)) for r in table.rows}


def test_runtime_block_cells(tmp_path):
    t = runtimes_table(make_run(tmp_path))
    rows = _rows(t)
    assert list(rows) == [(m, rt) for m in ("six", "one") for rt in P50]
    speed = "Speed-up over eager"
    p50 = "p50 (ms), N=10"
    assert rows[("six", "torch-eager")][speed] == "1.00"
    assert rows[("six", "onnxruntime")][speed] == "4.00"
    assert rows[("one", "torch-compile")][p50] == "3.300"
    compile_row = rows[("six", "torch-compile")]
    assert compile_row["Prepare (s)"] == "10.0" and compile_row["Recompiles (s)"] == "4.0"
    assert compile_row["Exact"] == "yes" and compile_row["Accuracy change (m)"] == "—"
    int8 = rows[("six", "torch-int8")]
    assert int8["Exact"] == "no" and int8["Accuracy metric"] == "minFDE@6"
    assert int8["Accuracy change (m)"] == "+0.250"  # minFDE@6, not the FDE@1 it improved
    one = rows[("one", "torch-int8")]
    assert one["Accuracy metric"] == "FDE@1" and one["Accuracy change (m)"] == "-0.125"
    assert "Runtimes" in render_table(t, "md")
    csv = render_table(t, "csv").splitlines()
    assert len(csv) == 1 + len(rows) and "0.25" in csv[4]


def test_latency_table_and_plot_show_every_runtime(tmp_path):
    run = make_run(tmp_path)
    t = latency_table(run)
    assert [r[1] for r in t.rows if r[0] == "six"] == list(P50)  # the registry's order
    assert latency_plot(run, tmp_path / "latency.png").stat().st_size > 0


def test_unstable_cells_are_marked_with_their_speed_up(tmp_path):
    run = make_run(tmp_path)
    f = dict(runtime="onnxruntime", threads=1, batch=1, n_agents=10)
    run.records.append(_rec("six", "latency_unstable", 1.0, **f))
    t = runtimes_table(run)
    rows = _rows(t)
    assert rows[("six", "onnxruntime")]["p50 (ms), N=10"].endswith("~")
    assert rows[("six", "onnxruntime")]["Speed-up over eager"].endswith("~")
    assert not rows[("six", "torch-compile")]["p50 (ms), N=10"].endswith("~")
    assert any(n.startswith("~: unstable") for n in t.notes)


def test_a_compile_cell_that_fell_back_is_never_quoted_as_compiled(tmp_path):
    from mpbench.report.lookup import FELL_BACK_MARK
    from mpbench.report.runtime_table import FELL_BACK

    run = make_run(tmp_path)
    for n in (1, 10, 100):
        f = dict(runtime="torch-compile", threads=1, batch=1, n_agents=n)
        run.records.append(_rec("six", "latency_fell_back", 1.0, **f))
        run.records.append(_rec("one", "latency_fell_back", 0.0, **f))
    t = runtimes_table(run)
    rows = _rows(t)
    six, one = rows[("six", "torch-compile")], rows[("one", "torch-compile")]
    assert six["Speed-up over eager"] == FELL_BACK
    assert six["p50 (ms), N=10"] == "1.100" + FELL_BACK_MARK
    assert one["Speed-up over eager"] == "2.00"  # compiled: quoted
    assert any(n.startswith(f"{FELL_BACK_MARK}: torch.compile fell back") for n in t.notes)
    cells = {r[1]: r[3:] for r in latency_table(run).rows if r[0] == "six"}
    assert all(c.endswith(FELL_BACK_MARK) for c in cells["torch-compile"])
    assert not any(c.endswith(FELL_BACK_MARK) for c in cells["torch-eager"])


def test_remeasured_cells_are_marked_with_their_speed_up(tmp_path):
    from mpbench.report.lookup import REMEASURED_MARK

    run = make_run(tmp_path)
    for rt in ("torch-eager", "onnxruntime"):  # one cell: all its systems measured again
        f = dict(runtime=rt, threads=1, batch=1, n_agents=10)
        run.records.append(_rec("six", "latency_attempts", 2.0, **f))
    t = runtimes_table(run)
    rows = _rows(t)
    assert rows[("six", "onnxruntime")]["p50 (ms), N=10"].endswith(REMEASURED_MARK)
    assert rows[("six", "onnxruntime")]["Speed-up over eager"] == "4.00" + REMEASURED_MARK
    assert not rows[("one", "onnxruntime")]["p50 (ms), N=10"].endswith(REMEASURED_MARK)
    assert any(n.startswith(f"{REMEASURED_MARK}: re-measured") for n in t.notes)


def test_a_refused_variant_is_noted_not_given_a_change(tmp_path):
    from mpbench.run.records import RunError

    run = make_run(tmp_path)
    run.records = [r for r in run.records if r.model != "six@torch-int8"]
    why = "torch-int8 not scored: predict never called the module swapped for torch-int8"
    run.errors.append(RunError("six@torch-int8", None, why))
    t = runtimes_table(run)
    assert _rows(t)[("six", "torch-int8")]["Accuracy change (m)"] == "—"
    assert f"not scored: six@torch-int8 failed: {why}" in t.notes
