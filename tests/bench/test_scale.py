"""The scale benchmark's parts (the benchmark itself is run by hand: `python -m
mpbench.bench.scale`): measuring a command from outside it, and the table with its targets."""

from __future__ import annotations

import sys

import pytest

from mpbench.bench.measure import measure
from mpbench.bench.scale import _parse_sizes
from mpbench.core.errors import MpbenchError
from mpbench.report.scale import render

HOLD = "import numpy as np, time; a = np.ones({n} // 8); time.sleep(0.6)"


def test_measure_sees_the_peak_of_a_process_and_of_its_children():
    one = measure([sys.executable, "-c", HOLD.format(n=300_000_000)])
    assert one.returncode == 0 and one.peak_process_gb >= 0.3
    # a parent holding 0.1 GB and a child holding 0.3 GB at the same time
    big = HOLD.format(n=300_000_000)
    child = f"import subprocess, sys; subprocess.run([sys.executable, '-c', {big!r}])"
    tree = measure(
        [
            sys.executable,
            "-c",
            f"import numpy as np; b = np.ones(100_000_000 // 8); exec({child!r})",
        ]
    )
    assert tree.returncode == 0
    assert 0.3 <= tree.peak_process_gb < 0.38  # the largest process: the child
    assert tree.peak_tree_gb >= 0.4  # both at once


def test_measure_counts_pages_a_forked_child_shares_once():
    share = (
        "import numpy as np, os, time; a = np.ones(300_000_000 // 8); pid = os.fork()\n"
        "time.sleep(0.8)\n"
        "if pid: os.waitpid(pid, 0)"
    )
    m = measure([sys.executable, "-c", share])
    assert m.returncode == 0 and m.peak_process_gb >= 0.3
    assert m.peak_tree_gb < 0.45  # 0.6 if the child's shared copy were counted again


def test_measure_reports_a_failing_command_and_its_output():
    m = measure([sys.executable, "-c", "import sys; print('boom'); sys.exit(3)"])
    assert m.returncode == 3 and "boom" in m.output


def _step(seconds: float, gb: float, **extra) -> dict:
    return {"seconds": seconds, "peak_process_gb": gb, "peak_tree_gb": gb, "returncode": 0,
            "output": "", "command": "x", **extra}  # fmt: skip


def test_the_table_checks_each_target_against_its_measurement():
    rows = {
        "av1:40000": {
            "scenes": 40_000, "store_gb": 1.4, "parse": _step(60, 0.6),
            **{f"reopen#{i}": _step(2.0, 0.2, inner={"seconds": s})
               for i, s in enumerate((0.8, 0.9, 1.5))},
            **{f"info#{i}": _step(s, 0.3) for i, s in enumerate((1.8, 2.5, 1.9))},
            "baselines": _step(50, 1.7, scored=4000),
        },
        "av1:205942": {"scenes": 205_942, "parse": _step(130, 0.7)},
    }  # fmt: skip
    env = {"command": "c", "git_sha": "s", "git_dirty": False, "python": "3.11", "cpu": "cpu",
           "cores": 2, "packages": {}}  # fmt: skip
    text = render(rows, env)
    lines = text.split("## Targets")[1].splitlines()
    cells = [[c.strip() for c in line.split("|")] for line in lines if line.startswith("| av1")]
    targets = {c[1]: c[3] for c in cells}
    assert targets == {
        "av1:40000 parse peak (tree) <= 1.5 GB": "met",
        "av1:40000 baselines peak (tree) <= 1.5 GB": "**missed**",
        "av1:40000 reopen in-process <= 1.0 s": "met",  # the median of 0.8, 0.9, 1.5
        "av1:40000 data info <= 2.0 s": "met",  # the median of 1.8, 2.5, 1.9
        "av1:205942 parse peak (tree) <= 1.5 GB": "met",
        "av1:205942 cold parse <= 120 s": "**missed**",
    }
    run = next(line for line in text.splitlines() if line.startswith("| av1:40000 | baselines"))
    assert [c.strip() for c in run.split("|")[3:-1]] == ["4,000", "50.0", "1.70 / 1.70", "80"]


def test_sizes_are_checked():
    assert _parse_sizes("av1:10000,av2:500") == [("av1", 10_000), ("av2", 500)]
    for bad in ("av3:100", "av1:x", "av1:5"):
        with pytest.raises(MpbenchError, match="--sizes"):
            _parse_sizes(bad)
