"""A parsing parent for tests/core/test_workers.py, run in its own process: an endless cold parse of
Argoverse 1 CSVs through `mpbench.data.bulk.iter_outcomes` on 2 worker processes, each worker
writing its pid into a folder as it parses, so that a test knows both are at work before it
kills this process. `python -c "from tests.core.workers_parent import main; main(FOLDER, MODE)"`.
"""

from __future__ import annotations

import functools
import itertools
import os
from pathlib import Path

WORKERS = 2
PR_GET_PDEATHSIG = 2  #: linux/prctl.h


def marked_parse(folder: str, items: list[tuple[str, bytes]]) -> list:
    """`parse_av1_batch`, after writing this worker's pid into `folder`."""
    from mpbench.data.av1 import parse_av1_batch

    (Path(folder) / str(os.getpid())).touch()
    return parse_av1_batch(items)


def main(folder: str, mode: str) -> None:
    """Parse forever. `mode`: "fork" (torch not loaded, so forked workers), "forkserver"
    (torch loaded first, as in `mpbench run`), "watch" (forked workers without the parent-death
    signal: only their watch on the parent)."""
    if mode == "forkserver":
        import torch  # noqa: F401  (what makes process_context choose forkserver)
    from mpbench.core import workers
    from mpbench.data.bulk import LoadOptions, iter_outcomes
    from tests.data.av1_files import av1_csv

    if mode == "watch":
        workers.death_signal = lambda: False
    print(workers.process_context().get_start_method(), flush=True)
    data = av1_csv(seed=0)
    items = ((f"{i}.csv", data) for i in itertools.count())
    opts = LoadOptions(cache=False, workers=WORKERS, progress=False)
    for _ in iter_outcomes(items, functools.partial(marked_parse, folder), opts):
        pass


def worker_state() -> tuple[int, list[str]]:
    """In a pool's worker: its parent-death signal (prctl PR_GET_PDEATHSIG) and its threads."""
    import ctypes
    import threading

    sig = ctypes.c_int(-1)
    ctypes.CDLL(None).prctl(PR_GET_PDEATHSIG, ctypes.byref(sig), 0, 0, 0)
    return sig.value, [t.name for t in threading.enumerate()]
