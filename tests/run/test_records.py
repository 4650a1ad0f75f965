"""Run files: the header, atomic writes, resuming, a killed run, and refusing to mix runs."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from baselines.constant_velocity import ConstantVelocity
from mpbench.core import atomic
from mpbench.core.errors import MpbenchError
from mpbench.core.locks import RUN_LOCK
from mpbench.run.record_rows import record_dicts, to_rows
from mpbench.run.records import SCHEMA_VERSION, Record, RunError, RunFile, RunHeader
from mpbench.run.suites import run_accuracy
from tests.registry_util import temp_model
from tests.run.test_runner import DATA, opts, test_ids  # noqa: F401 (fixtures)

IDENTITY = {
    "data": "synthetic:scenes=40,seed=2",
    "split": "val",
    "content_hash": "abc123",
    "map": "auto",
    "settings": {"miss_threshold_m": 2.0, "p_floor": 0.05, "min_criterion": "fde"},
}


def rec(model: str, metric: str = "ADE", value: float = 1.0, k: int = 1) -> Record:
    return Record(model, metric, value, k, "val", 4)


def test_header_describes_the_environment(tmp_path):
    h = RunHeader.new(**IDENTITY)
    assert h.git_sha is None or len(h.git_sha) == 40
    assert h.cores >= 1 and h.cpu and h.python.startswith("3.11")
    assert "numpy" in h.packages and h.mpbench_version and h.created
    assert "env" in h.threads
    run = RunFile.open(tmp_path, h)
    d = json.loads((tmp_path / "run.json").read_text())
    assert d["schema"] == SCHEMA_VERSION and d["header"]["content_hash"] == "abc123"
    assert RunFile.load(tmp_path).header == run.header


def test_records_round_trip_nan_as_null(tmp_path):
    run = RunFile.open(tmp_path, RunHeader.new(**IDENTITY))
    run.add([rec("a"), rec("a", "DAC", math.nan)], {"a": {"input_kind": "Traj."}})
    d = json.loads((tmp_path / "run.json").read_text())
    assert record_dicts(d)[1]["value"] is None and d["records"]["rows"][1][2] is None
    back = RunFile.load(tmp_path / "run.json")
    assert back.records[0] == replace(rec("a"), session=0) and math.isnan(back.records[1].value)
    assert back.models == {"a": {"input_kind": "Traj."}}


def test_write_is_atomic(tmp_path, monkeypatch):
    run = RunFile.open(tmp_path, RunHeader.new(**IDENTITY))
    run.add([rec("a")])
    before = (tmp_path / "run.json").read_text()

    def crash(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(atomic.os, "replace", crash)
    with pytest.raises(OSError):
        run.add([rec("b")])
    assert (tmp_path / "run.json").read_text() == before
    # no temporary left; the lock is there while the run is open
    assert sorted(p.name for p in tmp_path.iterdir()) == [RUN_LOCK, "run.json"]


def test_errors_replaced_when_a_model_is_retried(tmp_path):
    run = RunFile.open(tmp_path, RunHeader.new(**IDENTITY))
    run.add_error(RunError("a", "s1", "boom"))
    run.add_error(RunError("b", None, "bad"))
    assert RunFile.load(tmp_path).errors == [
        RunError("a", "s1", "boom"),
        RunError("b", None, "bad"),
    ]
    run.add([rec("a")])
    assert RunFile.load(tmp_path).errors == [RunError("b", None, "bad")]
    assert run.done("a") and not run.done("b") and not run.done("a", "latency")


def test_forget_drops_a_models_kinds_and_its_runtime_rows_and_nothing_else(tmp_path):
    run = RunFile.open(tmp_path, RunHeader.new(**IDENTITY))
    lat = replace(rec("a", "p50_ms"), kind="latency")
    run.add([rec("a"), rec("a@int8"), lat, rec("ab"), rec("b")],
            details={"accuracy": {"a": 1, "b": 2}, "latency": {"a": 3}})  # fmt: skip
    run.add_error(RunError("a@int8", None, "bad"))
    run.forget({"a"}, ("accuracy",))
    assert [(r.model, r.kind) for r in run.records] == [
        ("a", "latency"), ("ab", "accuracy"), ("b", "accuracy"),
    ]  # fmt: skip
    assert run.details == {"accuracy": {"b": 2}, "latency": {"a": 3}} and not run.errors
    assert len(RunFile.load(tmp_path).records) == 5  # the file, until the next add


@pytest.mark.parametrize("field", ["split", "content_hash", "map", "settings", "task"])
def test_header_mismatch_refused(tmp_path, field):
    RunFile.open(tmp_path, RunHeader.new(**IDENTITY)).add([rec("a")])
    other = dict(IDENTITY)
    other[field] = {"min_criterion": "ade"} if field == "settings" else "other"
    with pytest.raises(MpbenchError, match=f"another run \\({field} .*choose another --out"):
        RunFile.open(tmp_path, RunHeader.new(**other))
    again = RunFile.open(tmp_path, RunHeader.new(**IDENTITY))  # the same run resumes
    assert again.records == [replace(rec("a"), session=0)] and len(again.sessions) == 2


def test_the_same_content_spelled_another_way_resumes(tmp_path):
    """The data are named by their content hash: another spelling of their path (or of the
    training source's) is the same run."""
    RunFile.open(tmp_path / "r", RunHeader.new(**IDENTITY)).add([rec("a")])
    other = {**IDENTITY, "data": f"{IDENTITY['data']}/", "train_data": "av1:./elsewhere"}
    again = RunFile.open(tmp_path / "r", RunHeader.new(**other))
    assert len(again.records) == 1 and len(again.sessions) == 2


SECOND_WRITER = """
import sys
from mpbench.core.errors import MpbenchError
from mpbench.run.records import RunFile, RunHeader
out = sys.argv[1]
header = RunHeader.new(**{identity!r})
print("follows", len(RunFile.follow(out).records), flush=True)  # a torchrun rank: no lock
for attempt in range(2):
    try:
        RunFile.open(out, header)
        print("opened", flush=True)
    except MpbenchError as e:
        print("refused", e, flush=True)
    sys.stdin.readline()
"""


def test_a_second_writer_is_refused_naming_the_first(tmp_path):
    """Another process opening a run folder this one writes is refused with one line naming
    this pid (and its command); it opens once this one lets go. Ranks that follow lock nothing."""
    out = tmp_path / "r"
    run = RunFile.open(out, RunHeader.new(**IDENTITY))
    run.add([rec("a")])
    assert RunFile.open(out, RunHeader.new(**IDENTITY)).lock is run.lock  # this process again
    code = SECOND_WRITER.format(identity=IDENTITY)
    root = Path(__file__).resolve().parents[2]
    with subprocess.Popen(
        [sys.executable, "-c", code, str(out)], cwd=root, text=True,
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    ) as child:  # fmt: skip
        assert child.stdout.readline() == "follows 1\n"
        refused = child.stdout.readline()
        assert refused.startswith(f"refused --out {out} is being written by pid {os.getpid()} (")
        assert "pytest" in refused or "python" in refused  # the holder's command
        del run
        assert not (out / RUN_LOCK).exists()  # released with the RunFile, the file removed
        child.stdin.write("\n")
        child.stdin.flush()
        assert child.stdout.readline() == "opened\n", child.stderr.read()
        child.stdin.write("\n")
        child.stdin.flush()
    assert child.returncode == 0


def test_a_stale_lock_of_a_killed_writer_does_not_block(tmp_path):
    (tmp_path / RUN_LOCK).write_text('{"pid": 999999, "host": "h", "command": "mpbench run"}')
    run = RunFile.open(tmp_path, RunHeader.new(**IDENTITY))
    assert json.loads((tmp_path / RUN_LOCK).read_text())["pid"] == os.getpid()
    del run


def test_not_a_run_file(tmp_path):
    (tmp_path / "run.json").write_text("{not json")
    with pytest.raises(MpbenchError, match=r"run\.json: not a readable run file"):
        RunFile.load(tmp_path)
    (tmp_path / "run.json").write_text('{"schema": 99, "header": {}}')
    with pytest.raises(MpbenchError, match="schema 99"):
        RunFile.load(tmp_path)
    with pytest.raises(MpbenchError, match="no such run file"):
        RunFile.load(tmp_path / "nope.json")


class Counting(ConstantVelocity):
    calls = 0

    def predict(self, scenes, maps=None):
        Counting.calls += 1
        return super().predict(scenes, maps)


class Killed(ConstantVelocity):
    """Dies like a killed process (KeyboardInterrupt is not caught as a model error) on its
    second batch of the scored split (`scored`: not the scenes `run` checks it on first),
    unless `alive`."""

    alive = False
    scored: frozenset[str] = frozenset()

    def __init__(self):
        super().__init__()
        self.batches = 0

    def predict(self, scenes, maps=None):
        self.batches += scenes[0].scene_id in Killed.scored
        if self.batches == 2 and not Killed.alive:
            raise KeyboardInterrupt
        return super().predict(scenes, maps)


def test_killed_run_keeps_finished_models_and_resumes(tmp_path, opts, test_ids):  # noqa: F811
    Killed.scored = frozenset(test_ids)
    with temp_model("test_counting", Counting), temp_model("test_killed", Killed):
        models = ["test_counting", "test_killed"]
        with pytest.raises(KeyboardInterrupt):
            run_accuracy(models, data=DATA, out=tmp_path, load_options=opts, batch=2)
        kept = RunFile.load(tmp_path)
        assert kept.done("test_counting") and not kept.done("test_killed")
        want = {"ADE", "FDE", "MR", "DAC", "predict_s", "renormalised_scenes"}
        assert {r.metric for r in kept.records} == want
        calls = Counting.calls
        Killed.alive = True
        try:
            run = run_accuracy(models, data=DATA, out=tmp_path, load_options=opts, batch=2)
        finally:
            Killed.alive = False
    assert Counting.calls == calls  # the finished model was skipped
    assert run.done("test_killed") and len(run.sessions) == 2
    assert [r for r in run.records if r.model == "test_counting"] == [
        r for r in kept.records if r.model == "test_counting"
    ]


def test_runner_refuses_another_source_in_the_same_dir(tmp_path, opts):  # noqa: F811
    run_accuracy(["constant_velocity"], data=DATA, out=tmp_path, load_options=opts)
    with pytest.raises(MpbenchError, match="choose another --out"):
        run_accuracy(
            ["constant_velocity"],
            data="synthetic:scenes=40,seed=3",
            out=tmp_path,
            load_options=opts,
        )


def test_a_file_older_than_a_setting_resumes(tmp_path):
    """A run file written before a setting existed takes it from the run that resumes it."""

    def header(**settings) -> RunHeader:
        return RunHeader(data="d", split="val", content_hash="h", map="auto", settings=settings)

    RunFile.open(tmp_path, header(a=1, cost={"n": [1, 2]}))
    run = RunFile.open(tmp_path, header(a=1, b=2, cost={"n": [1, 2], "only": [2]}))
    assert run.header.settings == {"a": 1, "b": 2, "cost": {"n": [1, 2], "only": [2]}}
    assert len(run.sessions) == 2
    with pytest.raises(MpbenchError, match="holds another run"):
        RunFile.open(tmp_path, header(a=1, b=3, cost={"n": [1, 2], "only": [2]}))
    with pytest.raises(MpbenchError, match="holds another run"):  # nested, as at the top
        RunFile.open(tmp_path, header(a=1, b=2, cost={"n": [1, 2], "only": [1]}))


def test_the_run_file_holds_one_record_a_line_and_reads_back_the_same():
    import json

    from mpbench.run.records import dumps_run

    records = [
        {"model": "m", "metric": "ADE", "value": 1.5, "k": 1, "split": "test", "n": 2,
         "kind": "accuracy", "min_criterion": None, "session": 0},
        {"model": "m", "metric": "latency_p50_ms", "value": None, "k": None, "split": "test",
         "n": 1, "kind": "latency", "min_criterion": None, "session": 1, "runtime": "onnxruntime",
         "group": "class=left"},
    ]  # fmt: skip
    doc = {
        "schema": 2,
        "header": {"data": "synthetic", "notes": ["a", "b"]},
        "records": to_rows(records),
        "details": {},
        "errors": [],
    }
    text = dumps_run(doc)
    assert json.loads(text) == doc and record_dicts(json.loads(text)) == records
    lines = text.splitlines()
    assert '      ["m", "ADE", 1.5, 1, 2, "accuracy", "test", null, 0],' in lines
    assert any(line.endswith('"onnxruntime", null, null, null, null, null, null, null, null, '
                             '"class=left"]') for line in lines)  # fmt: skip
    empty = {**doc, "records": to_rows([])}
    assert json.loads(dumps_run(empty)) == empty
    old = {**doc, "schema": 1, "records": records}  # schema 1: a dict a record
    assert json.loads(dumps_run(old)) == old and record_dicts(old) == records


def test_a_schema_1_file_reads_and_resumes_as_schema_2(tmp_path):
    import json

    run = RunFile.open(tmp_path, RunHeader.new(**IDENTITY))
    run.add([rec("a"), rec("a", "DAC", math.nan)])
    d = json.loads(run.path.read_text())
    run.lock.release()
    d["schema"], d["records"] = 1, record_dicts(d)  # as schema 1 wrote it
    run.path.write_text(json.dumps(d))
    assert RunFile.load(tmp_path).records == run.records
    again = RunFile.open(tmp_path, RunHeader.new(**IDENTITY))
    assert again.records == run.records
    assert json.loads(again.path.read_text())["schema"] == 2


@pytest.mark.parametrize(
    "records, why",
    [({"fields": ["model"], "rows": [["a", 1]]}, "a row of 2 values for 1 fields"),
     ({"rows": []}, "KeyError"), ({"fields": [], "rows": 3}, "TypeError")],
)  # fmt: skip
def test_a_malformed_records_block_is_one_line_naming_the_file(tmp_path, records, why):
    import json

    run = RunFile.open(tmp_path, RunHeader.new(**IDENTITY))
    run.lock.release()
    d = json.loads(run.path.read_text())
    run.path.write_text(json.dumps({**d, "records": records}))
    with pytest.raises(MpbenchError, match=rf"run.json: malformed run file .*{why}"):
        RunFile.load(tmp_path)


def test_a_run_of_the_old_file_name_content_hash_says_why_it_cannot_resume(tmp_path):
    old = {**IDENTITY, "content_hash": "9819e3ec7284c87a1d8958ba01f7c40137e8286c"}  # SHA-1
    RunFile.open(tmp_path / "r", RunHeader.new(**old)).add([rec("a")])
    with pytest.raises(MpbenchError, match="written before the scenes were hashed"):
        RunFile.open(tmp_path / "r", RunHeader.new(**IDENTITY))
