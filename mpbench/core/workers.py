"""Process pools whose workers end with the process that opened them, however it ends.

A pool's worker waits for tasks on a pipe whose write end it holds itself, so a parent killed
with SIGKILL left its workers asleep for good (issue 30: two parsers of 160 MB each, ten minutes
after `kill -9` of `mpbench data info`). `process_pool` is the one way mpbench opens a pool
(tests/core/test_workers.py refuses any other); each worker first runs `end_with`:

- on Linux, prctl(PR_SET_PDEATHSIG, SIGKILL): the kernel kills the worker when its parent ends;
  then a check that the parent is still the one expected, as it may have ended before the ask;
- everywhere, a daemon thread that waits for the opening process to end (on a pidfd where
  Linux has them, else looking at its pid every WATCH_S) and then exits the worker.

Under forkserver (`process_context`, once torch is loaded) a worker's parent is the fork server,
and the server waits for all its workers to end (they hold its "alive" pipe) while they would
wait for it: the server asks for the same signal as it starts (`mpbench.core.forkserver_guard`,
preloaded), so main -> server -> workers end together, and the workers' thread watches the
opening process itself.

The kernel's signal follows the parent *thread*: a pool must be used (its first `submit` forks)
by a thread that outlives it, as a `with` block in one thread is.
"""

from __future__ import annotations

import ctypes
import multiprocessing as mp
import os
import select
import signal
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

PR_SET_PDEATHSIG = 1  #: linux/prctl.h
WATCH_S = 0.5  #: seconds between two looks at the opening process
ORPHANED = 128 + signal.SIGKILL  #: a worker's exit status when its parent is gone
FORKSERVER_GUARD = "mpbench.core.forkserver_guard"  #: preloaded by the fork server


def process_context() -> mp.context.BaseContext:
    """fork where it is safe: fast, and a user's script needs no `__main__` guard. A process that
    has imported torch may hold its thread pools, which a forked child can hang on: forkserver,
    whose server is to preload FORKSERVER_GUARD (if it is not running yet)."""
    if "fork" in mp.get_all_start_methods() and "torch" not in sys.modules:
        return mp.get_context("fork")
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(["__main__", FORKSERVER_GUARD])
    return ctx


@dataclass(frozen=True)
class Opener:
    """The process that opened a pool, as its workers know it."""

    pid: int
    direct: bool  #: the workers are its own children (fork, spawn), not the fork server's


def process_pool(
    workers: int,
    initializer: Callable[..., object] | None = None,
    initargs: tuple = (),
    ctx: mp.context.BaseContext | None = None,
) -> ProcessPoolExecutor:
    """A ProcessPoolExecutor of `workers` processes (`ctx`, None: `process_context()`) that end
    with this process; each runs `initializer(*initargs)` after `end_with`."""
    ctx = ctx or process_context()
    opener = Opener(os.getpid(), ctx.get_start_method() != "forkserver")
    return ProcessPoolExecutor(workers, ctx, _start, (opener, initializer, initargs))


def _start(opener: Opener, initializer: Callable[..., object] | None, initargs: tuple) -> None:
    end_with(opener)
    if initializer is not None:
        initializer(*initargs)


def death_signal() -> bool:
    """Ask Linux to SIGKILL this process when its parent (thread) ends; False where it cannot."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return False
    prctl.argtypes = [ctypes.c_int, *[ctypes.c_ulong] * 4]
    prctl.restype = ctypes.c_int
    return prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0


def end_with(opener: Opener) -> None:
    """Make this worker end when `opener` ends (see the module docstring); exit now if it has."""
    death_signal()
    try:
        pidfd = os.pidfd_open(opener.pid) if hasattr(os, "pidfd_open") else None
    except ProcessLookupError:
        os._exit(ORPHANED)
    except OSError:  # a kernel without pidfds (before 5.3), or not allowed
        pidfd = None
    if (opener.direct and os.getppid() != opener.pid) or _gone(opener, pidfd, 0):
        os._exit(ORPHANED)
    watch = threading.Thread(
        target=_watch, args=(opener, pidfd), name="mpbench-watch-parent", daemon=True
    )
    watch.start()


def _watch(opener: Opener, pidfd: int | None) -> None:
    while not _gone(opener, pidfd, WATCH_S):
        pass
    os._exit(ORPHANED)


def _gone(opener: Opener, pidfd: int | None, wait: float) -> bool:
    """Whether `opener` has ended, waiting for it up to `wait` seconds. A pidfd turns readable
    as its process ends; without one, a direct child is re-parented when its parent ends and a
    fork server's child asks the kernel whether the pid is still there."""
    if pidfd is not None:
        poll = select.poll()
        poll.register(pidfd, select.POLLIN)
        return bool(poll.poll(wait * 1000))
    time.sleep(wait)
    if opener.direct:
        return os.getppid() != opener.pid
    try:
        os.kill(opener.pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:  # there, another user's: the pid was reused
        return True
    return False
