"""A cache of parsed scenes, keyed by the content of the files they came from.

One store per load (`mpbench.data.store`: Arrow IPC files, read a record batch at a time on a
repeat load, so the scenes come back as views of the batch that holds them). The
key is a digest of the loader's version and code and of the source files' contents (and names,
which give scene ids): an edited file changes the key even when its name and stat do not. The
contents' digests come from each source's manifest (`mpbench.data.manifest`), which hashes only
the files whose stat changed. Nothing evicts a store but `mpbench cache prune`
(`mpbench.data.housekeeping`).

Location: `mpbench.core.cache_keys.default_cache_dir()` (`$MPBENCH_CACHE_DIR`, else
`$XDG_CACHE_HOME/mpbench`, else `~/.cache/mpbench`), where its keys come from too;
`--cache-dir` overrides it and `--no-cache` bypasses it. Deleting the folder is always safe.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from mpbench.core.cache_keys import default_cache_dir
from mpbench.core.errors import DataError
from mpbench.core.log import say
from mpbench.core.scene import Scene
from mpbench.data.dataset import Dataset
from mpbench.data.store import StoreWriter, mark_used, open_store

STORE_PREFIX = "store-"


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
