"""A command's wall time and peak memory, measured from outside it, as a user would see them.

`measure(cmd)` runs a command as a child process and returns its wall seconds and two peaks,
read from /proc every `SAMPLE_S` seconds: `peak_process_gb`, the largest high-water mark of the
resident set (VmHWM) of any one process of it, and `peak_tree_gb`, the largest memory of the
command and all its descendants (worker processes) at one moment (a peak shorter than a sample
can be missed). The tree's memory sums each process's proportional set size (Pss): a page that
n processes share (a forked worker's copy-on-write pages, torch's libraries) counts 1/n in each,
so the sum is what the tree occupies, where a sum of resident sets counts such a page n times.
Not `ru_maxrss`: a child forked from a large process
(pytest, say) keeps that process's resident set as its own maximum from before its exec. Linux
only.
"""

from __future__ import annotations

import os
import subprocess
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path

SAMPLE_S = 0.1  #: seconds between two samples of the process tree's memory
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


def _proc_kb(pid: int, name: str, field: str) -> int:
    """A "<field> <n> kB" line of /proc/<pid>/<name>, in kB; 0 where it cannot be read."""
    try:
        for line in Path(f"/proc/{pid}/{name}").read_text().splitlines():
            if line.startswith(field):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        pass
    return 0


def _pss_kb(pid: int) -> int:
    """The process's proportional set size, or its resident set where smaps_rollup (Linux
    4.14) cannot be read."""
    return _proc_kb(pid, "smaps_rollup", "Pss:") or _proc_kb(pid, "status", "VmRSS:")


def _tree(root: int) -> tuple[int, int]:
    """(bytes of memory `root` and every process descending from it occupy now, as a sum of
    proportional set sizes; the largest high-water mark of the resident set among them), from
    /proc."""
    parent = {}
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            stat = Path(entry.path, "stat").read_text()
            parent[int(entry.name)] = int(stat[stat.rindex(")") + 2 :].split()[1])
        except (OSError, ValueError, IndexError):
            continue
    total, hwm, todo = 0, 0, [root]
    while todo:
        pid = todo.pop()
        total += _pss_kb(pid) * 1024
        hwm = max(hwm, _proc_kb(pid, "status", "VmHWM:") * 1024)
        todo += [c for c, p in parent.items() if p == pid]
    return total, hwm


def measure(cmd: list[str], env: dict | None = None, cwd: Path | None = None) -> Measured:
    """Run `cmd` to its end: its wall time, peaks and output (see the module docstring)."""
    log = Path(os.environ.get("TMPDIR", "/tmp")) / f"mpbench-measure-{os.getpid()}.log"
    peak, done = [0, 0], threading.Event()  #: tree sum, largest process
    with open(log, "w+b") as out:
        t0 = time.perf_counter()
        child = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=env, cwd=cwd)

        def sample() -> None:
            while not done.wait(SAMPLE_S):
                tree, hwm = _tree(child.pid)
                peak[0], peak[1] = max(peak[0], tree), max(peak[1], hwm)

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        _, status, _usage = os.wait4(child.pid, 0)
        seconds = time.perf_counter() - t0
        done.set()
        sampler.join()
        child.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        text = out.read().decode(errors="replace")[-TAIL:]
    log.unlink(missing_ok=True)
    process = peak[1]
    return Measured(seconds, process / GB, max(peak[0], process) / GB, child.returncode, text)
