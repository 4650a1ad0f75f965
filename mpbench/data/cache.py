"""A cache of parsed scenes, keyed by the content of the files they came from.

One store per load (`mpbench.data.store`: Arrow IPC files, read a record batch at a time on a
repeat load, so the scenes come back as views of the batch that holds them). The
key is a digest of the loader's version and code and of the source files' contents (and names,
which give scene ids): an edited file changes the key even when its name and stat do not. The
contents' digests come from each source's manifest (`mpbench.data.manifest`), which hashes only
the files whose stat changed. Nothing evicts a store but `mpbench cache prune`
(`mpbench.data.housekeeping`).

Location: `$MPBENCH_CACHE_DIR`, else `$XDG_CACHE_HOME/mpbench`, else `~/.cache/mpbench`;
`--cache-dir` overrides it and `--no-cache` bypasses it. Deleting the folder is always safe.
"""

from __future__ import annotations

import functools
import hashlib
import os
from collections.abc import Iterable
from pathlib import Path

from mpbench import __version__
from mpbench.core.errors import DataError
from mpbench.core.log import say
from mpbench.core.scene import Scene
from mpbench.data.dataset import Dataset
from mpbench.data.store import StoreWriter, mark_used, open_store

#: Bump when parsing changes what a file turns into: old stores then miss instead of lying.
#: 2: the Arrow store (1 was a folder of .npy arrays, `scenes-<key>/`).
CACHE_FORMAT = 2
STORE_PREFIX = "store-"


def default_cache_dir() -> Path:
    if os.environ.get("MPBENCH_CACHE_DIR"):
        return Path(os.environ["MPBENCH_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "mpbench"


@functools.cache
def code_digest() -> str:
    """A digest of the code that turns files into scenes and maps (`mpbench/core/scene.py`,
    `mpbench/data/`, `mpbench/maps/`): any edit to it makes every cached pack miss, so a pack
    never outlives the code that wrote it, whether or not CACHE_FORMAT was bumped."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha1()
    parsing = [root / "core" / "scene.py", *root.glob("data/**/*.py"), *root.glob("maps/**/*.py")]
    for f in sorted(parsing):
        h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def cache_key(*parts: str) -> str:
    """The key of a store: the source's contents (`parts`) and the code that parses them."""
    return _digest(f"mpbench {__version__} cache {CACHE_FORMAT} {code_digest()}", parts)


def content_key(*parts: str) -> str:
    """The digest of a source's contents alone (`parts`: its files' names and digests, or a
    generator's version and settings), which an edit of mpbench's code leaves as it is (its
    store is rebuilt meanwhile: `cache_key`): `LoadResult.content_hash`, shown by `data info`.
    A run's `content_hash` is of the scenes themselves (`mpbench.data.identity`)."""
    return _digest("mpbench content 1", parts)


def _digest(head: str, parts: tuple[str, ...]) -> str:
    h = hashlib.sha1(head.encode())
    for p in parts:
        h.update(b"\0" + p.encode())
    return h.hexdigest()


class SceneCache:
    """Stores of parsed scenes under one folder, one `store-<key>/` per key (`mpbench.data.store`);
    also the folder of the sources' manifests (`mpbench.data.manifest`)."""

    def __init__(self, root: Path | None = None):
        self.root = Path(root) if root else default_cache_dir()

    def path(self, key: str) -> Path:
        return self.root / f"{STORE_PREFIX}{key}"

    def load(self, key: str) -> tuple[Dataset, list[DataError]] | None:
        """The store for `key` opened (and its use recorded), or None if there is none or it
        cannot be used; then it is rebuilt, and one line says why."""
        path = self.path(key)
        if not path.is_dir():
            return None
        store = open_store(path)
        if isinstance(store, str):
            say(f"cache store {path} is {store}: rebuilt")
            return None
        mark_used(path)
        return Dataset.of(store), store.rejected

    def writer(self, key: str, source: str) -> StoreWriter:
        """A writer of the store for `key` (`finish()` puts it in place)."""
        return StoreWriter(self.path(key), source)

    def save(self, key: str, source: str, outcomes: Iterable[Scene | DataError]) -> Path:
        """Write every outcome (scenes and rejections, in order) as the store for `key`."""
        with self.writer(key, source) as w:
            for item in outcomes:
                w.add(item)
            return w.finish()
