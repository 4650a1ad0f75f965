"""The training table from a made-up run: a row per checkpoint with a recorded training, per
seed file for a model scored over several, none for baselines or untrained weights."""

from __future__ import annotations

from mpbench.report.layout import render_table
from mpbench.report.tables import render
from mpbench.report.training import has_training, training_table
from mpbench.run.records import Record, RunFile, RunHeader
from tests.report.helpers import balanced, md_rows


def _weights(path: str, epoch: int, runs: int, stopped: str | None, val: float) -> dict:
    training = {"epochs_run": runs, "epoch_cap": 100, "epoch": epoch, "stopped": stopped,
                "select": "minFDE@6", "val": val, "mode_top1": 0.5, "seconds": 600.0,
                "threads": 1, "world_size": 1}  # fmt: skip
    return {"source": "checkpoint", "path": path, "sha1": "f" * 40, "trained_on": "synthetic",
            "selected_on": "val", "epoch": epoch, "training": training}  # fmt: skip


def make_run(tmp_path) -> RunFile:
    header = RunHeader(data="synthetic", split="test", content_hash="abc", map="auto", settings={})
    run = RunFile(tmp_path / "run.json", header)
    recs = [Record(m, "minFDE", 3.0, 6, "test", 10) for m in ("cv", "one", "seeded", "random")]
    seeds = [
        {"checkpoint": "/x/seeded/seed0.pt", "weights": _weights("/x/seeded/seed0.pt", 20, 28,
         "early: no better val minFDE@6 in 8 epochs", 2.5)},
        {"checkpoint": "/x/seeded/seed1.pt", "weights": _weights("/x/seeded/seed1.pt", 100, 100,
         "at the epoch cap (100)", 2.7)},
    ]  # fmt: skip
    meta = {
        "cv": {"family": "baseline"},
        "one": {"weights": _weights("/ckpt/one.pt", 7, 15, None, 3.1)},
        "seeded": {"weights": {"source": "checkpoint", "trained_on": "synthetic"}},
        "random": {"weights": {"source": "random", "task": "av1"}},
    }
    run.add(recs, meta, details={"accuracy": {"seeded": {"seeds": seeds}}})
    return run


def test_one_row_per_trained_checkpoint_in_the_accuracy_order(tmp_path):
    run = make_run(tmp_path)
    assert has_training(run)
    rows = md_rows(render_table(training_table(run), "md"))[1:]
    assert [r[:2] for r in rows] == [["one", "one.pt"], ["seeded", "seed0.pt"],
                                     ["seeded", "seed1.pt"]]  # fmt: skip
    assert [r[3:6] for r in rows] == [["15 (100)", "7", "—"], ["28 (100)", "20", "early"],
                                      ["100 (100)", "100", "epoch cap"]]  # fmt: skip
    assert rows[1][6] == "minFDE@6 2.500" and rows[1][8] == "10.0 (1 x 1)"


def test_csv_keeps_full_values_and_tex_is_balanced(tmp_path):
    run = make_run(tmp_path)
    csv = render_table(training_table(run), "csv").splitlines()
    assert csv[0].startswith("source,model,checkpoint,") and len(csv) == 4
    assert "/x/seeded/seed1.pt" in csv[3] and "at the epoch cap (100)" in csv[3]
    run.save()
    assert balanced(render(run.path, "training", "tex"))


def test_a_run_without_trained_checkpoints_has_no_training_table(tmp_path):
    header = RunHeader(data="synthetic", split="test", content_hash="abc", map="auto", settings={})
    run = RunFile(tmp_path / "run.json", header)
    run.add([Record("cv", "FDE", 8.0, 1, "test", 10)], {"cv": {"family": "baseline"}})
    assert not has_training(run) and training_table(run).rows == []


def test_a_second_stage_is_noted_with_the_checkpoint_it_started_from(tmp_path):
    header = RunHeader(data="synthetic", split="test", content_hash="abc", map="auto", settings={})
    run = RunFile(tmp_path / "run.json", header)
    staged = _weights("/x/st/seed0.pt", 42, 50, "early", 3.2)
    staged["training"].update(init="1234567890abcdef", init_epoch=32)
    meta = {
        "st": {"weights": staged},
        "one": {"weights": _weights("/ckpt/one.pt", 7, 15, None, 3.1)},
    }
    run.add([Record(m, "minFDE", 3.0, 6, "test", 10) for m in ("st", "one")], meta)
    notes = training_table(run).notes
    assert len(notes) == 1 and notes[0].startswith("st: a second stage (`mpbench train --init`)")
    assert "seed0.pt from 1234567890ab (its epoch 32)" in notes[0]


def test_the_trained_by_column_names_each_stretchs_git_where_checkpoints_keep_it(tmp_path):
    """A column only where some checkpoint says which code trained it: the start's revision,
    then each resume's from its epoch on, "?" for a stretch run before it was kept."""
    assert "trained by (git)" not in training_table(make_run(tmp_path)).headers
    run = make_run(tmp_path)
    t = run.models["one"]["weights"]["training"]
    code = {"git_sha": "a" * 40, "git_dirty": False}
    t["resumed_after"] = [4, 9]
    t["trained_by"] = [{"after_epoch": 0, "trainer": code},
                       {"after_epoch": 9, "trainer": {**code, "git_sha": "b" * 40,
                                                      "git_dirty": True}}]  # fmt: skip
    table = training_table(run)
    assert table.headers[-1] == "trained by (git)" and "Trained by" in table.caption
    by = {r[1]: r[-1] for r in table.rows}
    assert by["one.pt"] == "aaaaaaa, ? (epoch 5 on), bbbbbbb-dirty (epoch 10 on)"
    assert by["seed0.pt"] == "—"
