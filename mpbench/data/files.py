"""Where a source's files come from: a folder, a single file, or a tar archive read as a stream.

Argoverse ships its splits as `.tar` / `.tar.gz` / `.tar.xz` archives of CSV folders; reading them
as a stream (never unpacking to disk) is a real use case, not a convenience.
"""

from __future__ import annotations

import fnmatch
import hashlib
import lzma
import os
import tarfile
import zlib
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from mpbench.errors import DataError

ARCHIVE_SUFFIXES = (".tar", ".tar.gz", ".tgz", ".tar.xz", ".txz", ".tar.bz2")
HASH = "sha1"  #: content digest for cache keys (fast with SHA extensions; not for security)
_HASH_THREADS = 4


def is_archive(path: Path) -> bool:
    return path.name.lower().endswith(ARCHIVE_SUFFIXES)


def list_files(path: Path, suffix: str, pattern: str = "*") -> list[Path]:
    """The files ending in `suffix` at `path`: the file itself, or all below a folder, sorted."""
    if not path.exists():
        raise DataError(str(path), "not found", "no such file or folder")
    if path.is_file():
        if not path.name.lower().endswith(suffix):
            raise DataError(str(path), "wrong file type", f"not a {suffix} file or a folder")
        return [path]
    files = sorted(
        Path(root) / name
        for root, _, names in os.walk(path)
        for name in fnmatch.filter(names, pattern + suffix)
    )
    if not files:
        raise DataError(str(path), "no data files", f"no {pattern}{suffix} files in this folder")
    return files


def digest_file(path: Path) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, HASH).hexdigest()


def digest_files(paths: list[Path]) -> list[str]:
    """Content digests of many files; hashing releases the GIL, so threads overlap reads.

    Each thread takes a contiguous share of the files: one task per file would cost more in
    scheduling than the hashing of a small file does.
    """
    n = max(1, min(_HASH_THREADS, len(paths)))
    shares = [paths[i::n] for i in range(n)]
    with ThreadPoolExecutor(n) as pool:
        digests = list(pool.map(lambda share: [digest_file(p) for p in share], shares))
    out = [""] * len(paths)
    for i, share in enumerate(digests):
        out[i::n] = share
    return out


def iter_archive(path: Path, suffix: str) -> Iterator[tuple[str, bytes]]:
    """(member name, bytes) of each regular member ending in `suffix`, in archive order.

    The archive is read as a stream (compression detected from its contents); a corrupt or
    truncated archive raises DataError naming it.
    """
    if not path.is_file():
        raise DataError(str(path), "not found", "no such archive")
    try:
        with tarfile.open(path, mode="r|*") as tar:
            for member in tar:
                if member.isfile() and member.name.lower().endswith(suffix):
                    f = tar.extractfile(member)
                    yield member.name, f.read() if f else b""
    except (tarfile.TarError, lzma.LZMAError, zlib.error, EOFError, OSError) as e:
        reason = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise DataError(str(path), "corrupt archive", f"corrupt archive: {reason}") from None
