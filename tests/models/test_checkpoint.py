"""What a run records of a checkpoint's training (`training_summary`)."""

from __future__ import annotations

from mpbench.models.checkpoint import training_summary


def _ckpt(epochs: int, cap: int, stopped: str | None) -> dict:
    history = [{"epoch": e + 1, "train_seconds": 2.0, "val_seconds": 0.5} for e in range(epochs)]
    return {"history": history, "settings": {"epochs": cap, "num_threads": 1}, "epoch": 3,
            "stopped": stopped, "world_size": 2,
            "val": {"select": "FDE@1", "value": 4.25, "mode_top1": None}}  # fmt: skip


def test_an_early_stop_is_summarised_from_the_history():
    s = training_summary(_ckpt(11, 100, "early: no better val FDE@1 in 8 epochs"))
    assert s == {"epochs_run": 11, "epoch_cap": 100, "epoch": 3,
                 "stopped": "early: no better val FDE@1 in 8 epochs", "select": "FDE@1",
                 "val": 4.25, "mode_top1": None, "seconds": 27.5, "threads": 1,
                 "world_size": 2}  # fmt: skip


def test_a_checkpoint_from_before_the_stop_reason_ran_to_its_cap():
    assert training_summary(_ckpt(30, 30, None))["stopped"] == "at the epoch cap"
    assert training_summary(_ckpt(12, 30, None))["stopped"] is None


def test_a_checkpoint_not_made_by_mpbench_train_has_no_summary():
    assert training_summary({"model": "m", "config": {}, "state_dict": {}}) is None
