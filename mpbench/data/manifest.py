"""A manifest of a source's files, as git's index is: each file's stat -> its content digest.

The cache is keyed by the contents of a source's files, but hashing 17 GB on every open does not
scale. The manifest records, per file, its stat (size, mtime_ns, ctime_ns, inode) with the digest
of its contents and the time that digest was taken; a later open stats every file and hashes only
those whose stat differs. ctime joins the stat because no user call sets it: an edit that keeps
the size and restores the mtime (`os.utime`, `cp -p`, `rsync -t`) still changes it.

**Racy files** (git's "racy clean" problem). File times have a granularity (a clock tick of a few
ms on Linux, 1 or 2 s on some file systems): a file written again within the tick of its recorded
stat keeps that stat. So an entry is trusted only if the file's mtime and ctime were more than
RACY_WINDOW_NS older than the moment before it was stat-ed and hashed (`checked_ns`): any later
write then carries a later time. An entry that is not is hashed again on the next open (and so
trusted from then on), and after a parse it is hashed again to check the parse read what was
hashed (`changed_file`).

One manifest per source path, in the cache folder: `manifests/<digest of the path>.arrow`, an
Arrow IPC file of (path, size, mtime_ns, ctime_ns, ino, digest, checked_ns). A manifest that is
missing, unreadable or of another format is an empty one: every file is hashed.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import xxhash

from mpbench.core.atomic import atomic_write
from mpbench.core.errors import MpbenchError
from mpbench.data.files import content_digest, digest_files

MANIFEST_FORMAT = 1
#: Times closer than this to the moment a file was hashed make its entry racy: covers a 2 s file
#: time granularity (FAT, some network file systems) and the kernel's coarse clock.
RACY_WINDOW_NS = 2_000_000_000
MANIFESTS = "manifests"  #: the cache's subfolder of manifests
clock_ns = time.time_ns  #: the clock `checked_ns` is read from (the file times' clock)
_SCHEMA = pa.schema(
    [
        ("path", pa.string()),
        ("size", pa.int64()),
        ("mtime_ns", pa.int64()),
        ("ctime_ns", pa.int64()),
        ("ino", pa.int64()),
        ("digest", pa.string()),
        ("checked_ns", pa.int64()),
    ],
    metadata={"mpbench_manifest_format": str(MANIFEST_FORMAT)},
)


STAT_FIELDS = ("size", "mtime_ns", "ctime_ns", "ino")
_MISSING = -1  #: the stat of a file that cannot be stat-ed: hashed every time, never recorded


def stat_of(path: Path | str) -> tuple[int, int, int, int]:
    """What `os.stat` says of a file that changes when the file does (STAT_FIELDS)."""
    try:
        st = os.stat(path)
    except OSError:
        return (_MISSING,) * 4
    return st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino


def _stats(paths: list[str] | list[Path]) -> np.ndarray:
    """(N, 4) int64: `stat_of` each file."""
    return np.array([stat_of(p) for p in paths], np.int64).reshape(len(paths), 4)


def racy(stats: np.ndarray, checked_ns: np.ndarray) -> np.ndarray:
    """(N,) bool: could the file have been written again after `checked_ns` keeping its stat
    (its mtime or ctime within RACY_WINDOW_NS of it), or has it no stat at all?"""
    newest = np.maximum(stats[:, 1], stats[:, 2])
    return (newest + RACY_WINDOW_NS >= checked_ns) | (stats[:, 0] == _MISSING)


@dataclass
class Snapshot:
    """The files of one load, in the order given, with their stat (N, 4), content digest and
    the moment each digest was taken (N,) ns."""

    paths: list[str] | list[Path]
    keys: list[str]  #: the absolute paths, as the manifest names them
    stats: np.ndarray
    digests: list[str]
    checked_ns: np.ndarray
    hashed: int = 0  #: files hashed for it (the others' digests came from the manifest)


class Manifest:
    """The manifest of the files under one source path (a folder or an archive), held as
    columns: its paths, their stats (N, 4), digests and `checked_ns` (N,)."""

    def __init__(self, cache_root: Path, source: Path):
        name = xxhash.xxh3_64_hexdigest(os.path.abspath(source).encode())
        self.file = Path(cache_root) / MANIFESTS / f"{name}.arrow"
        self.cwd = os.getcwd()
        self.paths: list[str] = []
        self.stats = np.zeros((0, 4), np.int64)
        self.digests: list[str] = []
        self.checked_ns = np.zeros(0, np.int64)
        self._read()
        self.index = {p: i for i, p in enumerate(self.paths)}

    def _read(self) -> None:
        try:
            with pa.memory_map(str(self.file)) as f:
                table = pa.ipc.open_file(f).read_all()
        except (OSError, pa.ArrowInvalid):
            return
        meta = table.schema.metadata or {}
        if meta.get(b"mpbench_manifest_format") != str(MANIFEST_FORMAT).encode() or not len(table):
            return
        # One array per column (ChunkedArray.to_numpy would import pandas: ~0.5 s).
        col = {c: pa.concat_arrays(table[c].chunks) for c in _SCHEMA.names}
        self.paths = col["path"].to_pylist()
        self.stats = np.stack([col[c].to_numpy() for c in STAT_FIELDS], 1).astype(np.int64)
        self.digests = col["digest"].to_pylist()
        self.checked_ns = col["checked_ns"].to_numpy().astype(np.int64)

    def snapshot(self, paths: list[str] | list[Path]) -> Snapshot:
        """Stat every file; the digest of each from the manifest where its entry is not racy and
        its stat unchanged, else hashed now."""
        checked = clock_ns()  # before any stat: see the module's note on racy files
        names = [str(p) for p in paths]
        stats = _stats(names)
        keys = [n if n.startswith("/") else os.path.join(self.cwd, n) for n in names]
        rows = np.array([self.index.get(k, -1) for k in keys], np.int64)
        known = rows >= 0
        old_stats = self.stats[rows[known]]
        old_checked = self.checked_ns[rows[known]]
        ok = np.zeros(len(paths), bool)
        ok[known] = (old_stats == stats[known]).all(1) & ~racy(old_stats, old_checked)
        digests = [self.digests[r] if k else "" for r, k in zip(rows, ok, strict=True)]
        checked_ns = np.full(len(paths), checked, np.int64)
        checked_ns[ok] = self.checked_ns[rows[ok]]
        stale = np.flatnonzero(~ok)
        for i, d in zip(stale, digests_of([paths[i] for i in stale]), strict=True):
            digests[i] = d
        return Snapshot(list(paths), keys, stats, digests, checked_ns, hashed=len(stale))

    def save(self, snap: Snapshot) -> None:
        """Replace the manifest by the snapshot's files that have a stat (atomic), if it
        differs; a failed write is a one-line error naming the manifest."""
        keep = snap.stats[:, 0] != _MISSING
        paths = [p for p, k in zip(snap.keys, keep, strict=True) if k]
        digests = [d for d, k in zip(snap.digests, keep, strict=True) if k]
        stats, checked = snap.stats[keep], snap.checked_ns[keep]
        if (
            paths == self.paths
            and digests == self.digests
            and np.array_equal(stats, self.stats)
            and np.array_equal(checked, self.checked_ns)
        ):
            return
        columns = [paths, *(stats[:, i] for i in range(4)), digests, checked]
        table = pa.table([pa.array(c) for c in columns], schema=_SCHEMA)

        def write(f) -> None:
            with pa.ipc.new_file(f, _SCHEMA) as w:
                w.write_table(table)

        try:
            atomic_write(self.file, write)
        except OSError as e:
            raise MpbenchError(
                f"cache manifest {self.file}: cannot write it ({e.strerror or e})"
            ) from None
        self.paths, self.digests, self.stats, self.checked_ns = paths, digests, stats, checked
        self.index = {p: i for i, p in enumerate(paths)}


def digests_of(paths: list[str] | list[Path]) -> list[str]:
    return digest_files(paths, content_digest)


def changed_file(snap: Snapshot) -> str | Path | None:
    """The first file of `snap` that is not as it was when the snapshot was taken: its stat
    differs, or it was racy and its contents differ (a same-tick write keeps the stat)."""
    now = _stats(snap.keys)
    moved = ~(now == snap.stats).all(1)
    check = np.flatnonzero(~moved & racy(snap.stats, snap.checked_ns))
    recheck = dict(zip(check, digests_of([snap.paths[i] for i in check]), strict=True))
    for i, p in enumerate(snap.paths):
        if moved[i] or (i in recheck and recheck[i] != snap.digests[i]):
            return p
    return None
