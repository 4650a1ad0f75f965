"""The training-memory benchmark's figures (the benchmark itself trains on 4,000 scenes, by hand):
per-epoch deltas of a child's snapshots, the speed against the setting before, the target
checked, and a snapshot of this process."""

from __future__ import annotations

import time

from mpbench.bench.training_memory import snapshot
from mpbench.report.training_memory import per_epoch, render, summary


def _mark(wall, user, sys_s, faults, peak, free=0.5):
    return {"wall_s": wall, "user_s": user, "sys_s": sys_s, "minor_faults": faults,
            "peak_rss_gb": peak, "rss_gb": peak, "heap_free_gb": free}  # fmt: skip


def _row(allocator, cpu_per_epoch, peaks, failed=None):
    marks = [_mark(10.0, 5.0, 1.0, 100, 0.8)]
    for i, peak in enumerate(peaks, 1):
        marks.append(_mark(10.0 + 20 * i, 5.0 + (cpu_per_epoch - 1) * i, 1.0 + i, 100 + 50 * i,
                           peak))  # fmt: skip
    row = {"model": "lstm_mhsa", "allocator": allocator, "scenes": 4000, "epochs_asked": 3,
           "setup": marks[0], "epochs": marks[1:]}  # fmt: skip
    return {**row, "failed": failed} if failed else row


def test_epochs_are_the_differences_of_the_snapshots():
    eps = per_epoch(_row("training", 8.0, [1.2, 1.3, 1.3]))
    assert [e["cpu_s"] for e in eps] == [8.0, 8.0, 8.0]
    assert [e["sys_s"] for e in eps] == [1.0, 1.0, 1.0]
    assert [e["wall_s"] for e in eps] == [20.0, 20.0, 20.0]
    assert [e["faults"] for e in eps] == [50, 50, 50]
    s = summary(_row("training", 8.0, [1.2, 1.3, 1.3]))
    assert (s["peak_gb"], s["by_epoch"], s["cpu_s"]) == (1.3, [1.2, 1.3, 1.3], 8.0)


def test_the_table_gives_speed_against_before_and_checks_the_target():
    rows = [_row("keep_freed", 10.0, [4.0, 5.5, 6.0]), _row("training", 8.0, [1.2, 1.3, 1.3])]
    text = render(rows, "python -m mpbench.bench.training_memory --out X")
    assert "| 1.25 " in text  # 10 s of CPU an epoch before, 8 s now
    assert (
        "lstm_mhsa (4,000 scenes, 3 epochs asked): peak 1.30 GB (within 3 GB), CPU speed 1.25"
        in text
    )
    slow = render([rows[0], _row("training", 12.0, [3.5, 3.5, 3.5])], "x")
    assert "peak 3.50 GB (over 3 GB), CPU speed 0.83 of before (below 90%)" in slow


def test_a_stopped_training_says_so():
    row = _row("keep_freed", 10.0, [4.0, 7.9], failed="exit 1: out of memory")
    assert "stopped: exit 1: out of memory" in render([row], "x")
    after = _row("training", 10.0, [1.5, 1.6], failed="stopped by hand")
    assert "peak 1.60 GB (within 3 GB; stopped after 2 epochs)" in render([row, after], "x")


def test_a_snapshot_reads_this_process():
    s = snapshot(time.perf_counter())
    assert s["peak_rss_gb"] >= s["rss_gb"] > 0 and s["user_s"] > 0


def test_a_joint_model_is_measured_at_its_own_task_and_its_rows_say_so():
    from mpbench.bench.training_memory import MODELS, training_task

    assert training_task("vectornet_joint") == "av2-multi" and training_task("vectornet") == "av2"
    assert "vectornet_joint" in MODELS  # every shipped AV2 checkpoint, the joint one too
    joint = [{**_row(a, c, p), "model": "vectornet_joint", "task": "av2-multi"}
             for a, c, p in (("keep_freed", 10.0, [2.0]), ("training", 10.0, [1.9]))]  # fmt: skip
    text = render(joint, "x")
    assert "| vectornet_joint (av2-multi) | training " in text
    assert "- vectornet_joint (av2-multi) (4,000 scenes" in text
