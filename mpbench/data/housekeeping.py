"""`mpbench cache list|prune`: the stores in a cache folder, and removing them by age or size.

Nothing else ever evicts a store. A store's last use is its `used.json` (`store.mark_used`),
else its creation. Besides stores (`store-<key>/`), a cache folder may hold packs of the
previous format (`scenes-<key>/`, never read again), unfinished stores (`.tmp-store-...`),
stores set aside to be removed (`.old-store-<key>-<pid>`: by a prune, or by a parse replacing a
store it could not open), manifests and map caches: list shows all but the last two.

An unfinished store is "being written" while its writer holds its lock (`store.WRITER_LOCK`),
and then never removed; "abandoned" if the lock is free (its parse was killed); plain
"unfinished" if it has no lock file (a writer of an older mpbench), then kept for
UNFINISHED_GRACE_S. Abandoned stores and set-aside ones left over by a removal cut short are
debris, removed by every prune whatever its --older-than and --max-size; the rest go by age and
size. A store is removed by renaming it aside first, so an open sees all of it or none; a
process that has it open keeps reading it (its files are unlinked, not cut).
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from tabulate import tabulate

from mpbench.core.errors import MpbenchError
from mpbench.core.locks import Holder, Lock, acquire, holder
from mpbench.data.cache import STORE_PREFIX
from mpbench.data.manifest import MANIFESTS
from mpbench.data.store import STORE_FORMAT, WRITER_LOCK, last_used, read_meta

OLD_PACK_PREFIX = "scenes-"  #: format 1: a folder of .npy arrays
UNFINISHED_PREFIX = ".tmp-"
LEFTOVER_PREFIX = ".old-"  #: a store set aside to be removed (`_remove`, `StoreWriter.finish`)
UNFINISHED_GRACE_S = 3600  #: how long an unfinished store without a lock file is kept
WRITING, ABANDONED, UNFINISHED, LEFT_OVER = "being written", "abandoned", "unfinished", "left over"
DEBRIS = (ABANDONED, LEFT_OVER)  #: removed by every prune
GB = 1e9
_UNITS = {"s": 1, "m": 60, "h": 3600, "d": 86400, "w": 7 * 86400}


@dataclass(frozen=True)
class StoreInfo:
    path: Path
    #: "ok", "old format", "unreadable", or (not in use) WRITING, ABANDONED, UNFINISHED, LEFT_OVER
    state: str
    source: str
    bytes: int
    scenes: int | None
    created: float  #: seconds since the epoch
    last_used: float
    writer: Holder | None = None  #: the process writing it (WRITING)

    def row(self) -> list:
        state = self.state
        if self.writer is not None and self.writer.pid is not None:
            state += f" (pid {self.writer.pid})"
        return [
            self.path.name,
            self.source,
            f"{self.bytes / 1e6:,.1f}",
            "-" if self.scenes is None else f"{self.scenes:,}",
            _date(self.created),
            _date(self.last_used),
            state,
        ]


def _date(t: float) -> str:
    return datetime.fromtimestamp(t, UTC).strftime("%Y-%m-%d %H:%M")


def _parse_date(text: object, default: float) -> float:
    try:
        return datetime.fromisoformat(str(text)).timestamp()
    except ValueError:
        return default


def _size(path: Path) -> int:
    total = 0
    for root, _, names in os.walk(path):
        for n in names:
            with contextlib.suppress(OSError):
                total += os.stat(os.path.join(root, n)).st_size
    return total


def _info(path: Path) -> StoreInfo:
    mtime = path.stat().st_mtime
    size = _size(path)
    if path.name.startswith(OLD_PACK_PREFIX):
        return StoreInfo(path, "old format", "-", size, None, mtime, mtime)
    if path.name.startswith(UNFINISHED_PREFIX):
        lock = path / WRITER_LOCK
        who = holder(lock)
        state = WRITING if who is not None else ABANDONED if lock.exists() else UNFINISHED
        return StoreInfo(path, state, "-", size, None, mtime, mtime, who)
    meta = read_meta(path)
    if isinstance(meta, str):
        state = LEFT_OVER if path.name.startswith(LEFTOVER_PREFIX) else "unreadable"
        return StoreInfo(path, state, "-", size, None, mtime, mtime)
    created = _parse_date(meta.get("created"), mtime)
    used = last_used(path) or meta.get("created")
    state = "ok" if meta.get("format") == STORE_FORMAT else "old format"
    if path.name.startswith(LEFTOVER_PREFIX):
        state = LEFT_OVER
    return StoreInfo(
        path,
        state,
        str(meta.get("source", "-")),
        size,
        meta.get("scenes"),
        created,
        _parse_date(used, created),
    )


def list_stores(root: Path) -> list[StoreInfo]:
    """The stores (of every state) in cache folder `root`, most recently used first."""
    root = Path(root)
    if not root.is_dir():
        return []
    prefixes = (STORE_PREFIX, OLD_PACK_PREFIX, UNFINISHED_PREFIX, LEFTOVER_PREFIX)
    found = [p for p in root.iterdir() if p.is_dir() and p.name.startswith(prefixes)]
    infos = []
    for p in found:
        with contextlib.suppress(FileNotFoundError):  # removed meanwhile (a parse, a prune)
            infos.append(_info(p))
    return sorted(infos, key=lambda s: -s.last_used)


def _others(root: Path, stores: list[StoreInfo]) -> str:
    """A line on what else the folder holds (not managed here)."""
    mine = {s.path.name for s in stores}
    manifests = root / MANIFESTS
    n_manifests = len(list(manifests.glob("*.arrow"))) if manifests.is_dir() else 0
    others = [p for p in root.iterdir() if p.name not in mine and p.name != MANIFESTS]
    size = sum(_size(p) if p.is_dir() else p.stat().st_size for p in others)
    return (
        f"also in {root}: {n_manifests} manifest(s), {len(others)} other entries "
        f"({size / 1e6:,.1f} MB: map caches and the like, not pruned)"
    )


def render_list(root: Path) -> str:
    stores = list_stores(root)
    if not stores:
        return f"no stores in {root}"
    head = ["store", "source", "MB", "scenes", "created (UTC)", "last use (UTC)", "state"]
    total = sum(s.bytes for s in stores)
    return (
        tabulate([s.row() for s in stores], headers=head, tablefmt="github")
        + f"\n\n{len(stores)} store(s), {total / GB:,.2f} GB in all; {_others(Path(root), stores)}"
    )


def parse_age(text: str) -> float:
    """`30d`, `12h`, `2w`, `90m`, `45s` or a number of days -> seconds; one-line error if not."""
    m = re.fullmatch(r"\s*(\d+(?:\.\d+)?)\s*([smhdw]?)\s*", text or "")
    if not m:
        raise MpbenchError(f"--older-than {text!r}: give a duration such as 30d, 12h or 2w")
    return float(m[1]) * _UNITS[m[2] or "d"]


def _removable(s: StoreInfo, now: float) -> bool:
    if s.state == WRITING:
        return False
    return s.state != UNFINISHED or now - s.last_used > UNFINISHED_GRACE_S


def to_prune(
    stores: list[StoreInfo], older_than_s: float | None, max_bytes: float | None, now: float
) -> list[StoreInfo]:
    """The stores to remove: debris (DEBRIS), those unused for longer than `older_than_s`, then
    the least recently used until the rest fit in `max_bytes`; never one being written."""
    gone = [
        s
        for s in stores
        if s.state in DEBRIS
        or (older_than_s is not None and now - s.last_used > older_than_s and _removable(s, now))
    ]
    if max_bytes is not None:
        kept = sorted((s for s in stores if s not in gone), key=lambda s: s.last_used)
        size = sum(s.bytes for s in kept)
        for s in kept:
            if size <= max_bytes:
                break
            if _removable(s, now):
                gone.append(s)
                size -= s.bytes
    return gone


def _remove(s: StoreInfo) -> bool:
    """Remove store `s`: renamed aside, then deleted. An abandoned store is set aside under
    its lock, taken here; False if it went meanwhile, or its lock was taken or removed (its
    writer was alive after all, and is finishing)."""
    lock = None
    try:
        if s.state == ABANDONED:
            lock = acquire(s.path / WRITER_LOCK, create=False)
            if not isinstance(lock, Lock):
                return False
        aside = s.path
        if s.state != LEFT_OVER:
            aside = s.path.with_name(f"{LEFTOVER_PREFIX}{s.path.name}-{os.getpid()}")
            s.path.rename(aside)
    except FileNotFoundError:
        return False
    except OSError as e:
        raise MpbenchError(f"cache store {s.path}: cannot remove it ({e.strerror})") from None
    finally:
        if isinstance(lock, Lock):
            lock.release()
    if not aside.exists():  # a left-over another process finished removing
        return False
    shutil.rmtree(aside, ignore_errors=True)
    return True


def _what(s: StoreInfo) -> str:
    return s.source if s.state not in DEBRIS else f"{s.state}, {s.source}"


def prune(
    root: Path,
    older_than: str | None = None,
    max_size_gb: float | None = None,
    dry_run: bool = False,
) -> str:
    """Remove the stores `to_prune` picks; what was (or, with `dry_run`, would be) removed."""
    if older_than is None and max_size_gb is None:
        raise MpbenchError("cache prune: give --older-than D, --max-size GB or both")
    if max_size_gb is not None and max_size_gb < 0:
        raise MpbenchError(f"--max-size {max_size_gb:g}: must be 0 or more")
    age = parse_age(older_than) if older_than is not None else None
    stores = list_stores(root)
    max_bytes = max_size_gb * GB if max_size_gb is not None else None
    gone = to_prune(stores, age, max_bytes, time.time())
    if not dry_run:
        gone = [s for s in gone if _remove(s)]
    verb = "would remove" if dry_run else "removed"
    freed = sum(s.bytes for s in gone)
    kept = [s for s in stores if s not in gone]
    lines = [f"{verb} {s.path.name} ({_what(s)}, {s.bytes / 1e6:,.1f} MB)" for s in gone]
    lines.append(
        f"{verb} {len(gone)} store(s), {freed / GB:,.2f} GB; kept {len(kept)}, "
        f"{sum(s.bytes for s in kept) / GB:,.2f} GB, in {root}"
    )
    return "\n".join(lines)
