"""Preloaded by multiprocessing's fork server (`mpbench.core.workers.process_context`): the server
asks Linux to SIGKILL it when the process that started it ends, and its workers, whose parent it is,
then get their own signal (`mpbench.core.workers.end_with`). Without it the server waits for its
workers to end, as they hold its "alive" pipe. No re-check is needed: if that process ended
before the ask, the server's own loop reads EOF on that pipe and exits (no worker holds it yet).

Imported anywhere but in the server's start-up, it does nothing.
"""

from __future__ import annotations

import sys
from multiprocessing import forkserver

from mpbench.core.workers import death_signal


def starting_forkserver() -> bool:
    """Whether this import runs inside `multiprocessing.forkserver.main`, the server's start."""
    frame = sys._getframe()
    while frame is not None:
        if frame.f_code is forkserver.main.__code__:
            return True
        frame = frame.f_back
    return False


if starting_forkserver():
    death_signal()
