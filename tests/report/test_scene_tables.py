"""The latency-data and map-size tables and plots, from records built in code."""

from __future__ import annotations

from mpbench.report.outputs import write_outputs
from mpbench.report.scene_plots import latency_data_plot, map_size_plot
from mpbench.report.scene_tables import latency_data_table, map_size_table
from mpbench.report.tables import render
from mpbench.run.records import Record, RunFile, RunHeader

KIND = "latency-data"


def _run(tmp_path) -> RunFile:
    header = RunHeader(data="synthetic", split="test", content_hash="ab" * 8, map="auto",
                       settings={})  # fmt: skip
    run = RunFile.open(tmp_path, header)
    common = dict(k=None, split="test", kind=KIND, threads=1, source="synthetic")
    recs = []
    for i, ms in enumerate((1.0, 3.0, 2.0)):
        recs.append(Record("vn", "latency_p50_ms", ms, n=1, runtime="predict", n_agents=i + 1,
                           n_polylines=10 * i, scene_id=f"s{i}", **common))  # fmt: skip
    for metric, v in (("latency_p50_ms", 2.0), ("latency_p90_ms", 2.8), ("latency_p99_ms", 2.98),
                      ("latency_max_ms", 3.0)):  # fmt: skip
        recs.append(Record("vn", metric, v, n=3, runtime="predict", **common))
    for n in (1, 10):
        for p in (0, 32):
            grid = dict(k=None, split="", n=1, n_agents=n, n_polylines=p)
            recs.append(Record("vn", "map_macs", 1e6 * (n + p), kind="complexity",
                               counter="fvcore", **grid))  # fmt: skip
            recs.append(Record("vn", "map_latency_p50_ms", 0.1 * (n + p), kind="latency",
                               runtime="torch-eager", threads=1, batch=1, **grid))  # fmt: skip
    worst = [{"scene_id": "s1", "n_agents": 2, "n_polylines": 10, "ms": 3.0}]
    recs.append(Record("vn", "latency_p50_ms", 0.4, None, "", 1, "latency", n_agents=10,
                       runtime="torch-eager", threads=1, batch=1))  # fmt: skip
    sample = {"source": "synthetic", "split": "test", "scene_ids": ["s0", "s1", "s2"],
              "of_scenes": 3, "seed": 1, "bound": 16}  # fmt: skip
    details = {KIND: {"sample": sample, "vn": {"worst": {"predict": worst}}}}
    run.add(recs, details=details)
    return run


def test_latency_data_table(tmp_path):
    run = _run(tmp_path)
    t = latency_data_table(run)
    (row,) = t.rows
    assert row[:7] == ["vn", "predict", "3", "2.000", "2.800", "2.980", "3.000"]
    assert row[7].startswith("s1 (2 agents, 10 polylines): 3.000 ms")
    assert "3 of 3 scenes" in t.caption
    assert "| vn" in render(tmp_path, KIND)


def test_map_size_table(tmp_path):
    run = _run(tmp_path)
    t = map_size_table(run)
    assert t.headers[-2:] == ["M=0", "M=32"]
    assert ["vn", "MACs (M)", "10", "10", "42"] in t.rows
    assert ["vn", "p50 ms, torch-eager", "1", "0.1", "3.3"] in t.rows
    assert "M=32" in render(tmp_path, "map-size", "tex")


def test_plots_and_outputs(tmp_path):
    run = _run(tmp_path)
    assert latency_data_plot(run, tmp_path / "a.png").stat().st_size > 0
    assert map_size_plot(run, tmp_path / "b.png").stat().st_size > 0
    write_outputs(run)
    for name in ("latency_data.md", "latency_data.png", "map_size.md", "map_size.tex",
                 "map_size.png"):  # fmt: skip
        assert (tmp_path / name).stat().st_size > 0, name


def test_no_plots_without_records(tmp_path):
    header = RunHeader(data="synthetic", split="test", content_hash="ab" * 8, map="auto",
                       settings={})  # fmt: skip
    run = RunFile.open(tmp_path, header)
    assert latency_data_plot(run, tmp_path / "a.png") is None
    assert map_size_plot(run, tmp_path / "b.png") is None
