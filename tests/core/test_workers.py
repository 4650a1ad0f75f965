"""Worker processes end with their parent however it ends (issue 30): a parsing parent killed
with SIGKILL leaves no process behind, forked or from the fork server (torch loaded); every pool
of the package is a `mpbench.core.workers.process_pool`. Linux: the tests read /proc."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mpbench.core import workers
from mpbench.core.workers import Opener, process_pool
from tests.core.workers_parent import WORKERS, worker_state

ROOT = Path(__file__).resolve().parents[2]
START_S = 120.0  #: failure bound: the parent's workers all at work (a torch import included)
END_S = 10.0  #: failure bound: every process of the killed parent gone
POLL_S = 0.05

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")


def _parents() -> dict[int, int]:
    """pid -> parent pid of every live (not zombie) process, from /proc/*/stat."""
    out = {}
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            stat = Path(entry.path, "stat").read_text()
        except OSError:
            continue
        state, ppid = stat[stat.rindex(")") + 2 :].split()[:2]
        if state != "Z":
            out[int(entry.name)] = int(ppid)
    return out


def _descendants(root: int) -> set[int]:
    parents, found, todo = _parents(), set(), [root]
    while todo:
        pid = todo.pop()
        kids = [c for c, p in parents.items() if p == pid]
        found.update(kids)
        todo += kids
    return found


def _until(cond, bound: float, what: str):
    """Poll `cond()` until it is true; fail naming `what` after `bound` seconds."""
    end = time.monotonic() + bound
    while not (got := cond()):
        if time.monotonic() > end:
            pytest.fail(f"not within {bound:.0f} s: {what}")
        time.sleep(POLL_S)
    return got


@pytest.mark.parametrize(
    "mode, method",
    [("fork", "fork"), ("forkserver", "forkserver"), ("watch", "fork")],
    ids=["forked", "forkserver-torch-loaded", "forked-watch-only"],
)
def test_a_parsing_parent_killed_with_sigkill_leaves_no_worker(tmp_path, mode, method):
    marks = tmp_path / "marks"
    marks.mkdir()
    code = f"from tests.core.workers_parent import main; main({str(marks)!r}, {mode!r})"
    parent = subprocess.Popen(
        [sys.executable, "-c", code], cwd=ROOT, stdout=subprocess.PIPE, text=True
    )
    tree: set[int] = set()
    try:

        def at_work() -> bool:
            assert parent.poll() is None, f"the parent ended first ({parent.returncode})"
            return len(list(marks.iterdir())) >= WORKERS

        _until(at_work, START_S, f"{WORKERS} workers parsing")
        assert parent.stdout.readline().strip() == method
        tree = _descendants(parent.pid)
        busy = {int(p.name) for p in marks.iterdir()}
        assert busy <= tree
        if method == "forkserver":  # the server (and the resource tracker) besides the workers
            assert len(tree) > len(busy)
        parent.send_signal(signal.SIGKILL)
        parent.wait()
        _until(lambda: not tree & set(_parents()), END_S, f"the end of {sorted(tree)}")
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        for pid in tree & set(_parents()):
            os.kill(pid, signal.SIGKILL)


def test_a_pool_worker_has_the_death_signal_and_the_watch():
    with process_pool(1) as pool:
        sig, threads = pool.submit(worker_state).result()
    assert sig == signal.SIGKILL
    assert "mpbench-watch-parent" in threads


@pytest.mark.parametrize("direct", [True, False], ids=["forked", "forkserver"])
def test_a_worker_whose_parent_ended_before_it_started_exits(direct):
    child = subprocess.Popen(
        [sys.executable, "-c", "import os; print(os.getpid())"], stdout=subprocess.PIPE, text=True
    )
    dead = int(child.communicate()[0])
    code = (
        "from mpbench.core.workers import Opener, end_with; "
        f"end_with(Opener({dead}, {direct})); print('still here')"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert (out.returncode, out.stdout) == (workers.ORPHANED, "")


@pytest.mark.parametrize("direct", [True, False], ids=["forked", "forkserver"])
def test_without_a_pidfd_the_watch_sees_the_parent_end(direct):
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    assert workers._gone(Opener(child.pid, direct), None, 0)
    here = os.getppid() if direct else os.getpid()
    assert not workers._gone(Opener(here, direct), None, 0)


#: What opens worker processes other than through `process_pool`: pools, processes, contexts,
#: a torch DataLoader's workers (torch's own watch looks at the parent only between two items).
POOL = re.compile(r"ProcessPoolExecutor\(|\bPool\(|\.Process\(|get_context\(|num_workers")


def test_every_pool_of_the_package_is_a_process_pool():
    package = ROOT / "mpbench"
    others = [
        f"{p.relative_to(ROOT)}:{i}"
        for p in sorted(package.rglob("*.py"))
        if p != package / "core" / "workers.py"
        for i, line in enumerate(p.read_text().splitlines(), 1)
        if POOL.search(line)
    ]
    assert not others, f"open worker processes with mpbench.core.workers.process_pool: {others}"
