"""Captions say what was measured: the task, the scored split and its kind, what the baselines
were fitted on and what each learned model was selected on; older headers still render."""

from __future__ import annotations

import pytest

from mpbench.core.task import AV2
from mpbench.report.measured import (
    fitted_text,
    measured_text,
    selected_text,
    split_kind,
    split_text,
)
from mpbench.run.records import RunFile, RunHeader


def header(**fields) -> RunHeader:
    base = dict(data="av2:/data/val", split="val", content_hash="0123456789abcdef", map="none",
                settings={})  # fmt: skip
    return RunHeader(**{**base, **fields})


@pytest.mark.parametrize(
    "kind, split, text",
    [
        ("official", "test", "the source's own test split"),
        ("hash", "test", "the test part of mpbench's 80/10/10 hash split"),
        ("generated", "test", "the synthetic world's generated test split"),
        ("official", "all", "every split of the source"),
        ("hash", "all", "every scene (no split)"),
    ],
)
def test_split_text(kind, split, text):
    assert split_text(split, kind) == text


def test_split_kind_of_older_headers():
    assert split_kind(header(split_kind="official")) == "official"
    assert split_kind(header()) == "hash"  # a real source, no kind recorded
    assert split_kind(header(data="synthetic:agents=4")) == "generated"


def test_fitted_on_the_same_or_another_source():
    assert fitted_text(header()) is None  # nothing fitted
    same = header(split_kind="official", train_content_hash="feedfacecafebeef00")
    assert fitted_text(same) == (
        "Baselines fitted on the source's own train split of the same data (data feedfacecafe)"
    )
    other = header(train_data="av2:/data/train", train_split="all", train_content_hash="f" * 40)
    assert (
        fitted_text(other) == "Baselines fitted on av2:/data/train, split all (data ffffffffffff)"
    )


def run_with(models: dict) -> RunFile:
    return RunFile("unused.json", header(split_kind="official", task=AV2.to_json()), models=models)


def test_selected_on_per_model_grouped():
    shipped = {"source": "shipped", "path": "x.pt", "task": "av2", "selected_on": "val",
               "trained_on": "synthetic"}  # fmt: skip
    own = {"source": "checkpoint", "selected_on": "val", "trained_on": "av2:/data/val"}
    run = run_with({
        "a": {"weights": shipped},
        "b": {"weights": dict(shipped)},
        "c": {"weights": {"source": "random"}},
        "d": {"weights": own},
        "e": {"weights": {"source": "checkpoint"}},
        "cv": {"family": "baseline"},
    })  # fmt: skip
    assert selected_text(run) == (
        "Learned models: a, b: shipped checkpoint, trained on synthetic, selected on its val "
        "split; c: random weights (no checkpoint); d: checkpoint given with --checkpoints, "
        "trained on av2:/data/val, selected on val, the split scored here; e: checkpoint given "
        "with --checkpoints, selection split not recorded"
    )
    assert selected_text(run, ["c", "cv"]) == "Learned models: c: random weights (no checkpoint)"
    assert selected_text(run, ["cv"]) is None


def test_measured_text_states_the_task_first():
    run = run_with({})
    assert measured_text(run, n="7", maps=True) == (
        "AV2 task: 5 s observed, 6 s predicted. Scored on av2:/data/val, the source's own val "
        "split (n = 7 scenes, data 0123456789ab); maps none."
    )
    old = RunFile("unused.json", header(n_with_map=3, train_content_hash="a" * 12))
    assert measured_text(old, scored="ADE scored on", maps=True) == (
        "AV1 task: 2 s observed, 3 s predicted. ADE scored on av2:/data/val, the val part of "
        "mpbench's 80/10/10 hash split (data 0123456789ab); maps none, 3 with a map. Baselines "
        "fitted on the train part of mpbench's 80/10/10 hash split of the same data (data "
        "aaaaaaaaaaaa)."
    )
