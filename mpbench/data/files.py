"""Where a source's files come from: a folder, a single file, or a tar archive read as a stream.

Argoverse ships its splits as `.tar` / `.tar.gz` / `.tar.xz` archives of CSV folders; reading them
as a stream (never unpacking to disk) is a real use case, not a convenience.
"""

from __future__ import annotations

import bz2
import fnmatch
import gzip
import hashlib
import lzma
import os
import tarfile
import zlib
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import BinaryIO

import xxhash

from mpbench.core.errors import DataError

ARCHIVE_SUFFIXES = (".tar", ".tar.gz", ".tgz", ".tar.xz", ".txz", ".tar.bz2")
HASH = "sha1"  #: `digest_file`: the digest recorded for files a run names (prediction files)
#: `content_digest`: the cache's digest of a source file. Not for security: XXH3-128 hashes
#: ~13 GB/s on one core here, SHA-1 (with SHA extensions) ~1.6 GB/s.
CONTENT_HASH = "xxh3_128"
_READ_BLOCK = 1 << 22  #: bytes read at a time while hashing a large file
_HASH_THREADS = 4


def is_archive(path: Path) -> bool:
    return path.name.lower().endswith(ARCHIVE_SUFFIXES)


def _matches(name: str, suffix: str, pattern: str = "*") -> bool:
    """Does the base name of `name` match `pattern + suffix` (the suffix in any case)?"""
    base = name.rsplit("/", 1)[-1]
    if not base.lower().endswith(suffix.lower()):
        return False
    return pattern == "*" or fnmatch.fnmatchcase(base[: len(base) - len(suffix)], pattern)


def list_names(path: Path, suffix: str, pattern: str = "*") -> list[str]:
    """The files ending in `suffix` at `path`, as `list_files` lists them, as strings: 40,000
    Paths cost ~0.5 s to make and print, more than the rest of a cached open."""
    if not path.exists():
        raise DataError(str(path), "not found", "no such file or folder")
    if path.is_file():
        if not _matches(path.name, suffix):
            raise DataError(str(path), "wrong file type", f"not a {suffix} file or a folder")
        return [str(path)]
    found: list[tuple[str, str]] = []  # (sort key, path)
    for root, _, names in os.walk(path):
        folder = Path(root)  # str(Path(root) / name) is this folder's text, "/", the name
        text = str(folder)
        prefix = "" if text == "." else text.rstrip("/") + "/"
        # Path's own order compares the parts; joined by NUL (in no name) they compare alike.
        key = "".join(f"{part}\0" for part in folder.parts)
        for name in names:
            if _matches(name, suffix, pattern):
                found.append((key + name, prefix + name))
    if not found:
        raise DataError(str(path), "no data files", f"no {pattern}{suffix} files in this folder")
    found.sort()
    return [name for _, name in found]


def list_files(path: Path, suffix: str, pattern: str = "*") -> list[Path]:
    """The files ending in `suffix` at `path`: the file itself, or all below a folder, sorted."""
    return [Path(n) for n in list_names(path, suffix, pattern)]


def digest_file(path: Path) -> str:
    """The content digest of a file; an unreadable one gets a marker, and is then reported as
    unreadable by the parse that follows, not here."""
    try:
        with open(path, "rb") as f:
            return hashlib.file_digest(f, HASH).hexdigest()
    except OSError as e:
        return f"unreadable:{e.errno}"


def content_digest(path: Path) -> str:
    """The cache's content digest of a file (CONTENT_HASH), read in blocks; an unreadable file
    gets a marker, as in `digest_file`."""
    h = xxhash.xxh3_128()
    try:
        with open(path, "rb") as f:
            while block := f.read(_READ_BLOCK):
                h.update(block)
    except OSError as e:
        return f"unreadable:{e.errno}"
    return h.hexdigest()


def digest_files(paths: list[Path], digest: Callable[[Path], str] = digest_file) -> list[str]:
    """`digest` of many files; reads release the GIL, so threads overlap them.

    Each thread takes a contiguous share of the files: one task per file would cost more in
    scheduling than the hashing of a small file does.
    """
    n = max(1, min(_HASH_THREADS, len(paths)))
    shares = [paths[i::n] for i in range(n)]
    with ThreadPoolExecutor(n) as pool:
        digests = list(pool.map(lambda share: [digest(p) for p in share], shares))
    out = [""] * len(paths)
    for i, share in enumerate(digests):
        out[i::n] = share
    return out


class _Counted:
    """A read-only stream that counts the bytes it hands out."""

    def __init__(self, f: BinaryIO):
        self.f, self.n = f, 0

    def read(self, size: int = -1) -> bytes:
        b = self.f.read(size)
        self.n += len(b)
        return b


def _decompressed(raw: BinaryIO) -> BinaryIO:
    """The decompressed stream of an archive, by its magic bytes. Unlike tarfile's own stream,
    these readers raise at the end of a truncated file instead of stopping quietly."""
    magic = raw.read(6)
    raw.seek(0)
    for prefix, opener in _COMPRESSION.items():
        if magic.startswith(prefix):
            return opener(raw)
    return raw


_COMPRESSION = {b"\xfd7zXZ\x00": lzma.open, b"\x1f\x8b": gzip.open, b"BZh": bz2.open}
_END_OF_ARCHIVE = 2 * tarfile.BLOCKSIZE  #: the two zero blocks every tar writer ends with


def iter_archive(path: Path, suffix: str, pattern: str = "*") -> Iterator[tuple[str, bytes]]:
    """(member name, bytes) of each regular member whose base name matches `pattern + suffix`,
    in archive order, as `list_files` matches files in a folder.

    The archive is read as a stream, never unpacked to disk. A corrupt or truncated archive
    (including one cut off between members, which tarfile alone accepts as complete) raises
    DataError naming it.
    """
    if not path.is_file():
        raise DataError(str(path), "not found", "no such archive")
    try:
        with open(path, "rb") as raw:
            stream = _Counted(_decompressed(raw))
            with tarfile.open(fileobj=stream, mode="r|") as tar:  # type: ignore[call-overload]
                for member in tar:
                    if member.isfile() and _matches(member.name, suffix, pattern):
                        f = tar.extractfile(member)
                        yield member.name, f.read() if f else b""
                end = tar.offset
            while stream.read(1 << 20):  # to the end: a truncated compressed stream raises here
                pass
    except (tarfile.TarError, lzma.LZMAError, zlib.error, EOFError, OSError) as e:
        reason = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise DataError(str(path), "corrupt archive", f"corrupt archive: {reason}") from None
    if stream.n - end < _END_OF_ARCHIVE:
        raise DataError(
            str(path),
            "corrupt archive",
            "corrupt archive: it ends without the end-of-archive marker (truncated?)",
        )
