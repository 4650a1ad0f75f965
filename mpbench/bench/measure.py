"""A command's wall time and peak memory, measured from outside it, as a user would see them.

`measure(cmd)` runs a command as a child process and returns its wall seconds and two peaks:
`peak_process_gb`, the largest resident set of any one process of it (the kernel's `ru_maxrss`
from `os.wait4`: exact, whatever the sampling), and `peak_tree_gb`, the largest sum of the
resident sets of the command and all its descendants (worker processes), sampled from /proc every
`SAMPLE_S` seconds (a peak shorter than that can be missed). Linux only.
"""

from __future__ import annotations

import os
import subprocess
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path

SAMPLE_S = 0.1  #: seconds between two samples of the process tree's memory
_PAGE = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096
GB = 1e9


@dataclass(frozen=True)
class Measured:
    seconds: float
    peak_process_gb: float
    peak_tree_gb: float
    returncode: int
    output: str  #: the command's stdout and stderr, the last `TAIL` characters

    def to_json(self) -> dict:
        return asdict(self)


TAIL = 4000


def _tree_rss(root: int) -> int:
    """Bytes resident in `root` and every process descending from it, now."""
    parent, rss = {}, {}
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            stat = Path(entry.path, "stat").read_text()
            fields = stat[stat.rindex(")") + 2 :].split()
            parent[int(entry.name)] = int(fields[1])
            rss[int(entry.name)] = int(fields[21]) * _PAGE
        except (OSError, ValueError, IndexError):
            continue
    total, todo = 0, [root]
    while todo:
        pid = todo.pop()
        total += rss.get(pid, 0)
        todo += [c for c, p in parent.items() if p == pid]
    return total


def measure(cmd: list[str], env: dict | None = None, cwd: Path | None = None) -> Measured:
    """Run `cmd` to its end: its wall time, peaks and output (see the module docstring)."""
    log = Path(os.environ.get("TMPDIR", "/tmp")) / f"mpbench-measure-{os.getpid()}.log"
    peak, done = [0], threading.Event()
    with open(log, "w+b") as out:
        t0 = time.perf_counter()
        child = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=env, cwd=cwd)

        def sample() -> None:
            while not done.wait(SAMPLE_S):
                peak[0] = max(peak[0], _tree_rss(child.pid))

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        _, status, usage = os.wait4(child.pid, 0)
        seconds = time.perf_counter() - t0
        done.set()
        sampler.join()
        child.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        text = out.read().decode(errors="replace")[-TAIL:]
    log.unlink(missing_ok=True)
    process = usage.ru_maxrss * 1024  # KiB on Linux
    return Measured(seconds, process / GB, max(peak[0], process) / GB, child.returncode, text)
