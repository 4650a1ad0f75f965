"""The keys and folder of mpbench's caches (parsed scenes, `mpbench.data.cache`; rasterised
maps, `mpbench.maps.provider`): a key digests what was read and the code that read it, so a
cached item never outlives either.

Location: `$MPBENCH_CACHE_DIR`, else `$XDG_CACHE_HOME/mpbench`, else `~/.cache/mpbench`.
"""

from __future__ import annotations

import functools
import hashlib
import os
from pathlib import Path

from mpbench import __version__

#: Bump when parsing changes what a file turns into: old stores then miss instead of lying.
#: 2: the Arrow store (1 was a folder of .npy arrays, `scenes-<key>/`).
CACHE_FORMAT = 2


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
    root = Path(__file__).resolve().parents[1]  # mpbench/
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
