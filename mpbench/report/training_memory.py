"""The training-memory benchmark's table (`mpbench.bench.training_memory`): peak RSS by epoch and
CPU per epoch of each model under each allocator setting, and the issue's target checked."""

from __future__ import annotations

import itertools

from tabulate import tabulate

TARGET_GB = 3.0  #: peak RSS of any shipped model's AV2 training on 4,000 scenes (issue 33)
TARGET_SPEED = 0.90  #: of the CPU speed of the setting before
BEFORE, AFTER = "keep_freed", "training"


def per_epoch(row: dict) -> list[dict]:
    """Each epoch's deltas: CPU (user + system) and system seconds, wall seconds, faults; and
    the peak RSS and heap at its end."""
    marks = [row["setup"], *row["epochs"]]
    out = []
    for a, b in itertools.pairwise(marks):
        out.append({
            "cpu_s": b["user_s"] + b["sys_s"] - a["user_s"] - a["sys_s"],
            "sys_s": b["sys_s"] - a["sys_s"],
            "wall_s": b["wall_s"] - a["wall_s"],
            "faults": b["minor_faults"] - a["minor_faults"],
            "peak_rss_gb": b["peak_rss_gb"],
            "heap_free_gb": b.get("heap_free_gb"),
        })  # fmt: skip
    return out


def _mean(xs: list[float]) -> float:
    return sum(xs) / len(xs) if xs else float("nan")


def summary(row: dict) -> dict:
    """A row's figures: the peak over the training, the peak after each epoch, means per epoch."""
    eps = per_epoch(row) if "setup" in row else []
    return {
        "peak_gb": max([row["setup"]["peak_rss_gb"], *(e["peak_rss_gb"] for e in eps)])
        if "setup" in row
        else float("nan"),
        "setup_gb": row["setup"]["peak_rss_gb"] if "setup" in row else float("nan"),
        "by_epoch": [e["peak_rss_gb"] for e in eps],
        "cpu_s": _mean([e["cpu_s"] for e in eps]),
        "sys_s": _mean([e["sys_s"] for e in eps]),
        "wall_s": _mean([e["wall_s"] for e in eps]),
        "faults": _mean([e["faults"] for e in eps]),
        "heap_free_gb": eps[-1]["heap_free_gb"] if eps else None,
    }


def _speed(rows: list[dict], row: dict, s: dict) -> str:
    """CPU speed against the same model's BEFORE row (its CPU per epoch over this one's)."""
    if row["allocator"] == BEFORE:
        return "1.00"
    same = ("model", "scenes", "epochs_asked")
    ref = [r for r in rows if r["allocator"] == BEFORE and r.get("epochs")
           and all(r[k] == row[k] for k in same)]  # fmt: skip
    return f"{summary(ref[0])['cpu_s'] / s['cpu_s']:.2f}" if ref and s["cpu_s"] else "-"


def _name(row: dict) -> str:
    """The model, with its task where that is not AV2's (a joint model's av2-multi)."""
    task = row.get("task", "av2")  # rows before the joint model's have no task: AV2's
    return row["model"] if task == "av2" else f"{row['model']} ({task})"


def table(rows: list[dict]) -> str:
    head = ["model", "allocator", "scenes", "peak RSS (GB)", "after setup", "peak after each epoch",
            "heap free at end", "CPU s / epoch", "of it system", "wall s / epoch",
            "minor faults / epoch", "CPU speed vs before"]  # fmt: skip
    body = []
    for r in sorted(rows, key=lambda r: (r["model"], r["scenes"], r["allocator"] != BEFORE)):
        s = summary(r)
        peak = f"{s['peak_gb']:.2f}" + (f" (stopped: {r['failed']})" if "failed" in r else "")
        free = "-" if s["heap_free_gb"] is None else f"{s['heap_free_gb']:.2f}"
        body.append([
            _name(r), r["allocator"], f"{r['scenes']:,}", peak, f"{s['setup_gb']:.2f}",
            ", ".join(f"{x:.2f}" for x in s["by_epoch"]), free, f"{s['cpu_s']:.1f}",
            f"{s['sys_s']:.1f}", f"{s['wall_s']:.1f}", f"{s['faults']:,.0f}",
            _speed(rows, r, s),
        ])  # fmt: skip
    return tabulate(body, headers=head, tablefmt="github", disable_numparse=True)


def verdict(rows: list[dict]) -> str:
    """The issue's target checked on the AFTER rows: peak and speed, model by model."""
    lines = []
    for r in sorted((r for r in rows if r["allocator"] == AFTER), key=lambda r: r["model"]):
        s = summary(r)
        ok = s["peak_gb"] <= TARGET_GB
        speed = _speed(rows, r, s)
        fast = speed != "-" and float(speed) >= TARGET_SPEED
        within = f"{'within' if ok else 'over'} {TARGET_GB:g} GB"
        if "failed" in r:
            within += f"; stopped after {len(r.get('epochs', []))} epochs"
        lines.append(f"- {_name(r)} ({r['scenes']:,} scenes, {r['epochs_asked']} epochs "
                     f"asked): peak {s['peak_gb']:.2f} GB ({within}), CPU speed "
                     f"{speed} of before ({'at least' if fast else 'below'} "
                     f"{TARGET_SPEED:.0%})")  # fmt: skip
    return "\n".join(lines)


def render(rows: list[dict], command: str) -> str:
    """README.md's text (the caller adds the provenance footer)."""
    epochs = sorted({r["epochs_asked"] for r in rows})
    return "\n".join([
        "# Training memory at the AV2 task, by allocator setting",
        "",
        "Each row trains one model on the first N synthetic train scenes at the AV2 task (5 s "
        "observed, 6 s predicted; a joint model at its multi-agent form av2-multi, as it is "
        f"trained) for {', '.join(map(str, epochs))} epochs (no early stop, "
        "1 thread, the default recipe), in a process of its own; a model's settings ran side "
        f"by side, sharing the machine's load. `{BEFORE}`: mmap off, no trimming, glibc's "
        f"tcache on (what `mpbench train` set before); `{AFTER}`: the same with the tcache off "
        "(`mpbench/train/memory.py`, whose docstring says why). Peak RSS is the process's "
        "VmHWM (the whole training, encoded data included); CPU is user + system seconds, a "
        "mean over the epochs (training and validation), the speed measure on a shared "
        "machine; wall seconds depend on the load. Heap free: glibc's free bytes in the heap "
        "after the last epoch, the fragmentation. The rows' own commands and environments are "
        "in `training_memory.json`.",
        "",
        table(rows),
        "",
        f"Against the target (at most {TARGET_GB:g} GB, at least {TARGET_SPEED:.0%} of the "
        "speed before):",
        "",
        verdict(rows),
        "",
        "Made by (each row's command is in `training_memory.json`; a folder's rows may come "
        "from several)",
        "",
        "```bash",
        *sorted({r.get("command", command) for r in rows} | {command}),
        "```",
    ])  # fmt: skip
