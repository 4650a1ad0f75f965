"""Bulk loading of file-per-scene sources: parallel parsing, progress, skip-and-count, cache.

Every real format (Argoverse 1 CSV, Argoverse 2 parquet) is one scene per file. A source gives a
batch parser, `parse([(name, data), ...]) -> [Scene | DataError, ...]` (`per_file` makes one from
a `parse(name, data) -> Scene` that raises DataError). This module runs it over a folder or an
archive stream across processes, skips and counts bad files (or stops at the first with `strict`),
and writes the scenes, as they come, into a store keyed by content (`mpbench.data.cache`).
"""

from __future__ import annotations

import functools
import time
from collections import Counter, deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Future
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from mpbench.core.cache_keys import cache_key, content_key
from mpbench.core.env import usable_cores
from mpbench.core.errors import DataError, MpbenchError
from mpbench.core.scene import Scene
from mpbench.core.workers import process_pool
from mpbench.data.cache import SceneCache
from mpbench.data.dataset import Dataset
from mpbench.data.files import content_digest, is_archive, iter_archive, list_names
from mpbench.data.manifest import Manifest, Snapshot, changed_file, digests_of

Parser = Callable[[str, bytes], Scene]
Outcome = Scene | DataError
BatchParser = Callable[[list[tuple[str, bytes]]], list[Outcome]]
Item = tuple[str, str | Path | bytes]  #: (name, a path to read or the bytes already read)

BATCH = 48  #: files per task sent to a worker
SERIAL_BELOW = 2 * BATCH  #: fewer files than this are parsed in-process
MAX_IN_FLIGHT_PER_WORKER = 4  #: bounds memory while streaming an archive


@dataclass(frozen=True)
class LoadOptions:
    strict: bool = False  #: the first bad file is fatal instead of skipped and counted
    cache: bool = True
    cache_dir: Path | None = None  #: None: `mpbench.core.cache_keys.default_cache_dir()`
    workers: int | None = None  #: parser processes; None: every core this process may use
    progress: bool = True  #: a progress bar on stderr when it is a terminal
    #: The task scenes are loaded for (`mpbench.core.task.Task`); None: the source's own. Real
    #: sources record what they record whatever it is; generated ones (synthetic) size their
    #: scenes by it: task.t_obs observed and task.horizon future steps.
    task: object | None = None


@dataclass
class LoadResult:
    """What a load produced, and what it had to skip."""

    spec: str
    #: after the split, if one was chosen: a `Dataset` (the store on disk) for a cached load,
    #: else a list
    scenes: Sequence[Scene]
    rejected: list[DataError] = field(default_factory=list)
    n_files: int = 0  #: files read, before any split
    seconds: float = 0.0
    cache: str = "off"  #: "hit", "miss" (parsed, then saved) or "off"
    content_hash: str = ""  #: digest of the source's contents: the cache key
    #: how the split was chosen: "official" (the dataset's own folders), "hash" (mpbench's
    #: 80/10/10 by scene id) or "generated" (a source that makes each split, as synthetic)
    split_kind: str = "hash"

    def rejected_by_kind(self) -> Counter:
        return Counter(e.kind for e in self.rejected)


def _guard(name: str, fn: Callable[[], Outcome]) -> Outcome:
    try:
        return fn()
    except DataError as e:
        return e
    except Exception as e:  # a parser bug must not sink a bulk load; counted, and fatal if strict
        return DataError(name, "parser error", f"parser error: {type(e).__name__}: {e}")


def _parse_each(parse: Parser, items: list[tuple[str, bytes]]) -> list[Outcome]:
    return [_guard(name, lambda d=data, n=name: parse(n, d)) for name, data in items]


def per_file(parse: Parser) -> BatchParser:
    """A batch parser (picklable, for worker processes) from a one-file parser."""
    return functools.partial(_parse_each, parse)


def _read(name: str, src: str | Path | bytes) -> bytes | DataError:
    if isinstance(src, bytes):
        return src
    try:
        return Path(src).read_bytes()
    except OSError as e:
        return DataError(name, "unreadable", f"cannot read: {e.strerror or e}")


def _parse_batch(parse: BatchParser, batch: list[Item]) -> list[Outcome]:
    """Read and parse one batch; a batch parser that fails is retried file by file."""
    read = [(name, _read(name, src)) for name, src in batch]
    ok = [(name, data) for name, data in read if isinstance(data, bytes)]
    try:
        parsed = parse(ok)
    except Exception:
        parsed = [_guard(n, lambda n=n, d=d: parse([(n, d)])[0]) for n, d in ok]
    it = iter(parsed)
    return [next(it) if isinstance(data, bytes) else data for _, data in read]


def _batches(items: Iterable[Item]) -> Iterator[list[Item]]:
    batch: list[Item] = []
    for item in items:
        batch.append(item)
        if len(batch) == BATCH:
            yield batch
            batch = []
    if batch:
        yield batch


def _died(batches: list[list[Item]]) -> MpbenchError:
    """The error of a worker process that died on one of the `batches` in flight."""
    n = sum(len(b) for b in batches)
    first, last = batches[0][0][0], batches[-1][-1][0]
    return MpbenchError(
        f"a parser process died on one of the {n} files from {first} to {last} (and the run "
        "stopped): parse again with --workers 1 to see the error"
    )


def _first(queue: deque) -> list[Outcome]:
    """The outcomes of the first batch in flight, then taken off the queue (kept there if its
    process died, so that the error names it)."""
    out = queue[0][0].result()
    queue.popleft()
    return out


def iter_outcomes(
    items: Iterable[Item], parse: BatchParser, opts: LoadOptions, total: int | None = None
) -> Iterator[Outcome]:
    """Parse every item, in parallel when worthwhile, yielding outcomes in the items' order.

    Memory stays bounded: at most MAX_IN_FLIGHT_PER_WORKER batches per worker are submitted or
    finished and waiting for an earlier one; a consumer that writes each outcome away (a store)
    holds no more than that.
    """
    workers = opts.workers or usable_cores()
    bar = tqdm(total=total, unit="file", disable=None if opts.progress else True, leave=False)

    def checked(out: list[Outcome]) -> list[Outcome]:
        bar.update(len(out))
        if opts.strict:
            for r in out:
                if isinstance(r, DataError):
                    raise r
        return out

    try:
        if workers == 1 or (total is not None and total < SERIAL_BELOW):
            for batch in _batches(items):
                yield from checked(_parse_batch(parse, batch))
            return
        with process_pool(workers) as pool:
            queue: deque[tuple[Future, list[Item]]] = deque()  # in item order
            try:
                for batch in _batches(items):
                    queue.append((pool.submit(_parse_batch, parse, batch), batch))
                    while len(queue) >= workers * MAX_IN_FLIGHT_PER_WORKER:
                        yield from checked(_first(queue))
                while queue:
                    yield from checked(_first(queue))
            except BrokenProcessPool:
                raise _died([b for _, b in queue]) from None
            except BaseException:
                for fut, _ in queue:
                    fut.cancel()
                raise
    finally:
        bar.close()


def parse_items(
    items: Iterable[Item], parse: BatchParser, opts: LoadOptions, total: int | None = None
) -> tuple[list[Scene], list[DataError]]:
    """Every item parsed (`iter_outcomes`), as the scenes and the rejections, in order."""
    scenes: list[Scene] = []
    rejected: list[DataError] = []
    for r in iter_outcomes(items, parse, opts, total):
        (rejected if isinstance(r, DataError) else scenes).append(r)
    return scenes, rejected


def load_files(
    spec: str,
    scheme: str,
    path: Path,
    suffix: str,
    parse: BatchParser,
    opts: LoadOptions,
    pattern: str = "*",
    companions: Callable[[Path], list[Path]] | None = None,
) -> LoadResult:
    """Load a folder, a single file, or (for `suffix` members) a tar archive of a file format.

    With the cache on, the key comes from the contents' digests in the source's manifest; a miss
    parses the files straight into a new store, chunk by chunk, and the scenes come back as a
    `Dataset` of it. `companions(file)` names other files that a file's parse reads (an
    Argoverse 2 scenario's map archive): their contents join the key. A file that changes while
    it is parsed is a one-line DataError, and nothing is cached.
    """
    start = time.perf_counter()
    cache = SceneCache(opts.cache_dir) if opts.cache else None
    if is_archive(path):
        if not path.is_file():
            raise DataError(str(path), "not found", "no such archive")
        keyed = [path]
        items: Iterable[Item] = (
            (f"{path.name}/{name}", data) for name, data in iter_archive(path, suffix, pattern)
        )
        total = None
    else:
        files = list_names(path, suffix, pattern)
        keyed: list[str] | list[Path] = files
        if cache and companions:
            keyed = [Path(f) for f in files]
            keyed += sorted({c for f in keyed for c in companions(f)})
        items = [(f, f) for f in files]
        total = len(files)

    if cache is None:
        # No key is needed, but the content hash still digests every file's bytes: a run's
        # identity must see an edited file (xxh3: a fraction of the parse's time).
        digests = [content_digest(path)] if is_archive(path) else digests_of(keyed)
        parts = _parts(scheme, path, keyed, digests)
        scenes, rejected = parse_items(items, parse, opts, total)
        state = "off"
    else:
        manifest = Manifest(cache.root, path)
        snap = manifest.snapshot(keyed)
        parts = _parts(scheme, path, keyed, snap.digests)
        key = cache_key(*parts)
        cached = cache.load(key)
        state = "hit"
        if cached is None:
            _parse_into_store(cache, key, spec, iter_outcomes(items, parse, opts, total), snap)
            cached = _reopen(cache, key)
            state = "miss"
        manifest.save(snap)
        scenes, rejected = cached
        if opts.strict and rejected:
            raise rejected[0]
    if not len(scenes) and not rejected:
        raise DataError(str(path), "no data files", f"no {pattern}{suffix} files in this archive")
    return LoadResult(
        spec=spec,
        scenes=scenes,
        rejected=rejected,
        n_files=len(scenes) + len(rejected),
        seconds=time.perf_counter() - start,
        cache=state,
        content_hash=content_key(*parts),
    )


def _parts(scheme: str, path: Path, keyed: Sequence[str | Path], digests: list[str]) -> list[str]:
    """What identifies a source's contents: its files' names and digests (an archive's name,
    in every item name, and digest)."""
    if is_archive(path):
        return [scheme, "archive", path.name, digests[0]]
    return [scheme, *(f"{f}:{d}" for f, d in zip(keyed, digests, strict=True))]


def _parse_into_store(
    cache: SceneCache, key: str, spec: str, outcomes: Iterable[Outcome], snap: Snapshot
) -> None:
    """Write `outcomes` as the store of `key`, unless a file of `snap` changed meanwhile."""
    with cache.writer(key, spec) as w:
        for r in outcomes:
            w.add(r)
        changed = changed_file(snap)
        if changed is not None:
            raise DataError(
                str(changed),
                "changed during parse",
                "changed while it was being read (its stat or contents differ before and after "
                "the parse); nothing was cached: load again",
            )
        w.finish()


def _reopen(cache: SceneCache, key: str) -> tuple[Dataset, list[DataError]]:
    """The store just written, opened."""
    opened = cache.load(key)
    if opened is None:
        raise MpbenchError(f"cache store {cache.path(key)}: cannot be opened after writing it")
    return opened
