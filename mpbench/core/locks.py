"""Advisory locks that keep one writer per output: a run folder (`run`, `score`), a checkpoint
being trained, a cache store being built.

A lock is flock(2) on a small file (`DIR/.run.lock` for a run folder) that names its holder: pid,
host, command and start. A second writer is refused with one line naming the first, instead of
both rewriting `run.json` from memory, each dropping what the other added. The kernel drops a
lock when its process ends, however it ends (kill -9 included), so a stale file never blocks:
the next writer takes the lock and rewrites the file. The file is removed when its lock is
released (a writer that finds it was removed under it tries again), so nothing is left behind.
flock is advisory and per open file: it keeps mpbench processes apart, not other programs, and
on network file systems only where they support flock. A forked child shares its parent's
lock (the same open file), so a parse worker left running keeps its parent's folder locked.
"""

from __future__ import annotations

import fcntl
import json
import os
import shlex
import socket
import sys
import time
import weakref
from dataclasses import asdict, dataclass, fields
from datetime import UTC, datetime
from pathlib import Path

from mpbench.core.errors import MpbenchError

RUN_LOCK = ".run.lock"  #: the lock file of a run folder
#: Tries (LOCK_RETRY_S apart) before a lock counts as held: someone probing it (`holder`)
#: holds it for microseconds, and a writer must not be refused for that.
LOCK_TRIES = 5
LOCK_RETRY_S = 0.05
HOLDER_BYTES = 4096  #: the most of a lock file read
COMMAND_CHARS = 200  #: the most of the holder's command written into the file

#: Locks this process holds, by lock file: a second open of one run folder reuses the first's.
_held: weakref.WeakValueDictionary[str, Lock] = weakref.WeakValueDictionary()


@dataclass(frozen=True)
class Holder:
    """Who holds a lock, as its file says (all None while the holder has not written it yet)."""

    pid: int | None = None
    host: str | None = None
    command: str | None = None
    started: str | None = None

    @classmethod
    def me(cls) -> Holder:
        from mpbench.core.env import invocation

        command = shlex.join([*invocation(), *sys.argv[1:]])
        if len(command) > COMMAND_CHARS:
            command = command[: COMMAND_CHARS - 1] + "…"
        started = datetime.now(UTC).isoformat(timespec="seconds")
        return cls(os.getpid(), socket.gethostname(), command, started)

    def __str__(self) -> str:
        if self.pid is None:
            return "another process (which has not named itself in the lock file yet)"
        host = "" if self.host in (None, socket.gethostname()) else f" on {self.host}"
        command = f" ({self.command})" if self.command else ""
        return f"pid {self.pid}{host}{command}"


def _read(fd: int) -> Holder:
    try:
        d = json.loads(os.pread(fd, HOLDER_BYTES, 0).decode())
        return Holder(**{f.name: d.get(f.name) for f in fields(Holder)})
    except (OSError, ValueError, AttributeError, TypeError):
        return Holder()


def _close(path: str, fd: int, pid: int) -> None:
    """Release a lock: remove its file (while still holding it), then close it. In a forked
    child, whose fd shares the parent's lock, only close."""
    if os.getpid() == pid:
        try:
            if os.path.samestat(os.stat(path), os.fstat(fd)):
                os.unlink(path)
        except OSError:
            pass
    os.close(fd)


class Lock:
    """An exclusive flock on `path`, held until `release()`, until the object is collected, or
    until the process ends."""

    def __init__(self, path: Path, fd: int):
        self.path = Path(path)
        self._finalizer = weakref.finalize(self, _close, str(path), fd, os.getpid())

    @property
    def held(self) -> bool:
        return self._finalizer.alive

    def release(self) -> None:
        self._finalizer()


def _same_file(path: Path, fd: int) -> bool:
    """Whether `path` is still the file `fd` has open (a releasing holder may have removed it)."""
    try:
        return os.path.samestat(os.stat(path), os.fstat(fd))
    except FileNotFoundError:
        return False


def _flock(fd: int) -> bool:
    for attempt in range(LOCK_TRIES):
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return True
        except BlockingIOError:
            if attempt + 1 < LOCK_TRIES:
                time.sleep(LOCK_RETRY_S)
    return False


def acquire(path: Path, create: bool = True) -> Lock | Holder | None:
    """Take the lock at `path` and write this process into it; or, if another process holds
    it, its Holder. With `create` False, a lock file that is absent is not made: None."""
    path = Path(path)
    flags = os.O_RDWR | os.O_CLOEXEC | (os.O_CREAT if create else 0)
    for _ in range(LOCK_TRIES):
        try:
            fd = os.open(path, flags, 0o666)
        except FileNotFoundError:
            if create:
                raise
            return None
        if not _flock(fd):
            holder = _read(fd)
            os.close(fd)
            return holder
        if _same_file(path, fd):
            os.ftruncate(fd, 0)
            os.pwrite(fd, json.dumps(asdict(Holder.me())).encode(), 0)
            return Lock(path, fd)
        os.close(fd)  # its holder removed it as it released it: try the new one
        if not create:
            return None
    return Holder()  # replaced under us again and again: someone else is taking it


def holder(path: Path) -> Holder | None:
    """Who holds the lock at `path`, None if nobody does (or there is no such file). Looks
    without taking it: a shared lock for an instant, which a writer's retries wait out."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return _read(fd)
    finally:
        os.close(fd)  # closing drops a shared lock taken
    return None


def _refusal(what: str, who: Holder, arg: str) -> MpbenchError:
    return MpbenchError(
        f"{what} is being written by {who}: wait for it to end, or choose another {arg}"
    )


def hold(path: Path, what: str, arg: str = "--out") -> Lock:
    """This process's lock at `path` (its folder made if absent): taken now, or the one it
    holds already; a one-line MpbenchError naming `what` and the holder if another process
    holds it, or if the lock file cannot be made (`what` is under a file, say)."""
    path = Path(path)
    key = os.path.realpath(path)
    mine = _held.get(key)
    if mine is not None and mine.held:
        return mine
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        got = acquire(path)
    except OSError as e:
        raise MpbenchError(f"{what}: cannot be written ({e.strerror or e})") from None
    if isinstance(got, Holder):
        raise _refusal(what, got, arg)
    _held[key] = got
    return got


def lock_run_folder(folder: Path) -> Lock:
    """The lock of run folder `folder` (`hold`): one writing process per folder."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise MpbenchError(f"--out {folder}: is a file, not a folder")
    return hold(folder / RUN_LOCK, f"--out {folder}")


def check_run_folder_free(folder: Path) -> None:
    """Refuse early (one line naming the holder) if another process writes run folder
    `folder`; takes nothing, so a refused command leaves no trace (`RunFile.open` locks)."""
    folder = Path(folder)
    key = os.path.realpath(folder / RUN_LOCK)
    if (mine := _held.get(key)) is not None and mine.held:
        return
    who = holder(folder / RUN_LOCK)
    if who is not None:
        raise _refusal(f"--out {folder}", who, "--out")
