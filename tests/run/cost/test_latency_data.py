"""The latency-data suite: per-scene records carry the scene's source, id and sizes (map
polylines only for the model that reads them), the summaries are numpy's percentiles of the
per-scene values, the sample is seeded and bounded, a re-run resumes, and `--suite
latency-data` writes its table and plot."""

from __future__ import annotations

import numpy as np
import pytest

from mpbench.cli import main
from mpbench.data.bulk import LoadOptions
from mpbench.profile.settings import CostSettings
from mpbench.report.tables import render
from mpbench.run.cost import latency_data
from mpbench.run.cost.latency_data import KIND, SUMMARY, sample_scenes
from mpbench.run.suites import run_suites

DATA = "synthetic:scenes=30,seed=9"
MODELS = ["vectornet", "constant_velocity"]
COST = CostSettings.of(quick=True)


def _run(out):
    opts = LoadOptions(cache_dir=out / "cache", progress=False)
    return run_suites(MODELS, (KIND,), data=DATA, out=out, load_options=opts, cost=COST)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("latency_data")
    _run(out)
    return out


@pytest.fixture(scope="module")
def run(folder):
    from mpbench.run.records import RunFile

    return RunFile.load(folder / "run.json")


def _scenes(run, model, runtime):
    return [
        r
        for r in run.records
        if r.kind == KIND and r.model == model and r.runtime == runtime and r.scene_id
    ]


def test_per_scene_records_carry_the_scene(run):
    sample = run.details[KIND]["sample"]
    ids = sample["scene_ids"]
    assert ids and sample["source"] == DATA
    for model, runtimes in (
        ("vectornet", ("predict", "torch-eager")),
        ("constant_velocity", ("predict",)),
    ):
        for runtime in runtimes:
            recs = _scenes(run, model, runtime)
            assert [r.scene_id for r in recs] == ids
            for r in recs:
                assert r.source == DATA and r.threads == 1 and r.n_agents >= 1 and r.value > 0
                assert r.metric == "latency_p50_ms" and r.n == 1
                if model == "vectornet":
                    assert isinstance(r.n_polylines, int) and r.n_polylines >= 0
                else:
                    assert r.n_polylines is None
    assert not _scenes(run, "constant_velocity", "torch-eager")  # a numpy model has no module


def test_scene_agents_are_the_scenes_own(run):
    from mpbench.data.sources import load_source

    scenes = {s.scene_id: s for s in load_source(DATA, "test", LoadOptions(progress=False)).scenes}
    for r in _scenes(run, "vectornet", "predict"):
        assert r.n_agents == scenes[r.scene_id].n_agents


def test_summaries_are_numpys_percentiles_of_the_scenes(run):
    for model, runtime in (("vectornet", "predict"), ("vectornet", "torch-eager")):
        values = np.array([r.value for r in _scenes(run, model, runtime)])
        for metric, q in SUMMARY.items():
            (rec,) = [
                r
                for r in run.records
                if (r.model, r.runtime, r.metric) == (model, runtime, metric) and r.scene_id is None
            ]
            assert rec.n == len(values)
            assert rec.value == pytest.approx(np.percentile(values, q), rel=1e-12)
    worst = run.details[KIND]["vectornet"]["worst"]["predict"]
    assert worst[0]["ms"] == max(r.value for r in _scenes(run, "vectornet", "predict"))


def test_a_rerun_resumes(folder, run, monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("a model already timed was timed again")

    monkeypatch.setattr(latency_data, "_time_model", refuse)
    again = _run(folder)
    assert again.records == run.records and not again.errors


def test_the_sample_is_seeded_and_bounded():
    scenes = [f"s{i}" for i in range(50)]
    a, b = sample_scenes(scenes, 16, seed=3), sample_scenes(scenes, 16, seed=3)
    assert a == b and len(a) == 16 == len(set(a))
    assert a == sorted(a, key=scenes.index)  # in the split's order
    assert sample_scenes(scenes, 16, seed=4) != a
    assert sample_scenes(scenes[:10], 16) == scenes[:10]


def test_the_table_renders(folder):
    md = render(folder / "run.json", "latency-data")
    assert "| vectornet" in md and "worst scene" in md and "p99 (ms)" in md
    assert "constant_velocity" in md


def test_cli_writes_the_table_and_plot(tmp_path, capsys):
    out = tmp_path / "r"
    argv = ["run", "--model", "constant_velocity", "--data", DATA, "--out", str(out)]
    argv += ["--cache-dir", str(tmp_path / "c"), "--suite", KIND, "--quick"]
    code = main(argv)
    printed, err = capsys.readouterr()
    assert code == 0, err
    for name in ("latency_data.md", "latency_data.tex", "latency_data.png"):
        assert (out / name).is_file()
    assert "constant_velocity" in (out / "latency_data.md").read_text()
    assert "| constant_velocity" in printed
