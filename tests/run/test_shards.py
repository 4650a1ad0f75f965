"""Scoring chunk by chunk (mpbench.run.shards, mpbench.eval.scoring): small chunks, 2 worker
processes and 2 torchrun ranks give the records of one process scoring the split at once; a worker
that dies is an error naming its chunk, and the run goes on.

The scenes are synthetic ones written as Argoverse 1 CSVs and read back through the cache, so
the evaluated split is a Dataset over the store on disk, as at full scale.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mpbench.data.bulk import LoadOptions
from mpbench.data.dataset import Dataset
from mpbench.data.synthetic.export import write_av1_csvs, write_av1_map
from mpbench.run.suites import run_accuracy
from tests.registry_util import temp_model

ROOT = Path(__file__).resolve().parents[2]
SCENES = 120  #: AV1 CSVs written; the hash split keeps ~12 as test
MODELS = ["constant_velocity", "nearest_neighbour", "lstm_mhsa"]
TIMED = ("predict_s", "fit_s")  #: wall seconds: the one thing that differs between runs
BATCH = 4  #: scenes per chunk: several chunks per worker and rank
EXACT = ["torch-eager"]  #: no MODEL@RUNTIME rows (the int8 runtimes' export costs minutes)


@pytest.fixture(scope="module")
def av1(tmp_path_factory):
    """(the data spec, the map spec, the cache folder) of SCENES AV1 CSVs in hash splits."""
    from mpbench.data.sources import load_source

    root = tmp_path_factory.mktemp("av1")
    scenes = load_source("synthetic:scenes=150,seed=5", "all").scenes[:SCENES]
    write_av1_csvs(list(scenes), root / "data", workers=1)
    write_av1_map(root / "map_files")
    return f"av1:{root / 'data'}", f"av1:{root / 'map_files'}", root / "cache"


def _run(av1, out: Path, models=MODELS, **kw):
    data, maps, cache = av1
    options = LoadOptions(cache_dir=cache, workers=1)
    return run_accuracy(
        models, data=data, map_spec=maps, out=out, load_options=options, runtimes=EXACT, **kw
    )


def _values(run) -> list[tuple]:
    """Every record but the timed ones, as comparable tuples (NaN as a string)."""
    out = []
    for r in run.records:
        if r.metric in TIMED:
            continue
        d = r.to_json()
        d.pop("session", None)
        out.append(json.dumps(d, sort_keys=True))
    return out


@pytest.fixture(scope="module")
def single(av1, tmp_path_factory):
    """One process, chunks of BATCH scenes: the reference run."""
    return _run(av1, tmp_path_factory.mktemp("single"), batch=BATCH)


def test_the_evaluated_split_is_a_dataset_on_disk(av1, single):
    from mpbench.data.evalset import load_eval_set

    data, _, cache = av1
    ev = load_eval_set(data, "test", LoadOptions(cache_dir=cache, workers=1))
    assert isinstance(ev.scenes, Dataset) and len(ev.scenes) == single.header.n_scenes
    assert single.header.n_with_map == single.header.n_scenes  # counted while scoring
    assert not single.errors and {r.model for r in single.records} == set(MODELS)


def test_chunks_give_the_records_of_the_split_scored_at_once(av1, single, tmp_path):
    """Constant velocity predicts each scene alone: its records are exact. Nearest neighbour's
    feature distances come from BLAS (scikit-learn's brute search), whose rounding depends on
    the number of queries with some kernels (OpenBLAS's SkylakeX one: 1 ulp in p-minADE), so
    its records agree to 1e-12. A torch model's prediction of a scene depends on the batch it is
    padded with at float32 rounding, so a run's records are those of its chunk size (the same
    in every worker and rank)."""
    whole = _run(av1, tmp_path / "whole", batch=1000)
    assert whole.header.n_scenes < 1000  # one chunk
    for a, b in zip(single.records, whole.records, strict=True):
        assert (a.model, a.metric, a.k, a.group) == (b.model, b.metric, b.k, b.group)
        if a.metric in TIMED:
            continue
        if a.model == "lstm_mhsa":
            assert a.value == pytest.approx(b.value, rel=1e-6, nan_ok=True)
        elif a.model == "nearest_neighbour":
            assert a.value == pytest.approx(b.value, rel=1e-12, nan_ok=True)
        else:
            assert a.value == b.value or (a.value != a.value and b.value != b.value)


def test_two_workers_give_the_records_of_one_process(av1, single, tmp_path):
    run = _run(av1, tmp_path / "workers", workers=2, batch=BATCH)
    assert _values(run) == _values(single)


class _DiesOn:
    """A model that kills its process on one scene (as a segfault would)."""

    modes = 1

    def __init__(self, scene_id: str):
        self.scene_id = scene_id

    def predict(self, scenes, maps=None):
        from baselines.constant_velocity import ConstantVelocity

        if any(s.scene_id == self.scene_id for s in scenes):
            os._exit(3)
        cv = ConstantVelocity()
        cv.task = self.task
        return cv.predict(scenes, maps)


def test_a_worker_that_dies_is_an_error_naming_its_chunk_and_the_run_goes_on(av1, single, tmp_path):
    from mpbench.data.evalset import load_eval_set

    data, _, cache = av1
    ev = load_eval_set(data, "test", LoadOptions(cache_dir=cache, workers=1))
    victim = ev.scenes[BATCH + 1].scene_id  # in chunk 1
    with temp_model("dies_in_a_worker", lambda: _DiesOn(victim)) as name:
        run = _run(av1, tmp_path / "dies", [name, "constant_velocity"], workers=2, batch=BATCH)
    (err,) = run.errors
    assert err.model == "dies_in_a_worker" and "worker process died on chunk 1 " in err.message
    assert err.scene_id == ev.scenes[BATCH].scene_id
    assert run.done("constant_velocity")


def _gloo() -> bool:
    import torch.distributed as dist

    return dist.is_available() and dist.is_gloo_available()


@pytest.mark.skipif(not _gloo(), reason="torch.distributed with the gloo backend is unavailable")
def test_two_torchrun_ranks_give_the_records_of_one_process(av1, single, tmp_path):
    data, maps, cache = av1
    out = tmp_path / "ranks"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    models = [a for m in MODELS for a in ("--model", m)]
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
           "-m", "mpbench", "run", *models, "--suite", "accuracy", "--data", data, "--map", maps,
           "--out", str(out), "--cache-dir", str(cache), "--workers", "1", "--batch", str(BATCH),
           "--runtime", *EXACT]  # fmt: skip
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    from mpbench.run.records import RunFile

    assert _values(RunFile.load(out)) == _values(single)
