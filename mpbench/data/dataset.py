"""`Dataset`: the scenes of stores on disk as a sequence of `Scene` views, opened in O(1) memory.

A Dataset is one or more opened stores (`mpbench.data.store`) with, for each, the rows it holds
(all, or a selection such as a split). It gives `len`, integer indexing, slicing (a Dataset
again), iteration and `iter_chunks(size)`; a scene is built when it is asked for, from the
record batch that holds it, decoded once for the scenes read in a row (one batch at a time is
kept decoded per store). Nothing holds every scene; a caller that makes a list of them does.

Not thread-safe (the decoded batch is shared); each process opens its own (a Dataset pickles as
the paths of its stores and its rows, and is opened again where it is unpickled).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np

from mpbench.core.errors import MpbenchError
from mpbench.core.scene import Scene
from mpbench.data.store import Chunk, SceneColumns, StoreFile, open_store


class _Part:
    """The rows of one store a Dataset holds (None: all of them, in order)."""

    def __init__(self, store: StoreFile, rows: np.ndarray | None = None):
        self.store, self.rows = store, rows
        self._decoded: tuple[int, int, Chunk] | None = None  #: rows [start, end) decoded

    def __len__(self) -> int:
        return len(self.store) if self.rows is None else len(self.rows)

    def row(self, i: int) -> int:
        return i if self.rows is None else int(self.rows[i])

    def scene(self, row: int) -> Scene:
        if self._decoded is None or not self._decoded[0] <= row < self._decoded[1]:
            b = int(np.searchsorted(self.store.starts, row, side="right")) - 1
            start, end = int(self.store.starts[b]), int(self.store.starts[b + 1])
            self._decoded = (start, end, self.store.chunk(b))
        return self._decoded[2].scene(row - self._decoded[0])

    def select(self, idx: np.ndarray) -> _Part:
        rows = idx if self.rows is None else self.rows[idx]
        return _Part(self.store, rows.astype(np.int64))


class Dataset(Sequence[Scene]):
    """Scenes of stores on disk, in order; see the module's docstring."""

    def __init__(self, parts: list[_Part]):
        self._parts = [p for p in parts if len(p)]
        self._ends = np.cumsum([len(p) for p in self._parts], dtype=np.int64)

    @classmethod
    def of(cls, store: StoreFile) -> Dataset:
        return cls([_Part(store)])

    @classmethod
    def concat(cls, datasets: Sequence[Dataset]) -> Dataset:
        return cls([_Part(p.store, p.rows) for d in datasets for p in d._parts])

    def __len__(self) -> int:
        return int(self._ends[-1]) if len(self._ends) else 0

    def _locate(self, i: int) -> tuple[_Part, int]:
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"scene {i} of a dataset of {n}")
        i %= n
        k = int(np.searchsorted(self._ends, i, side="right"))
        start = int(self._ends[k - 1]) if k else 0
        return self._parts[k], i - start

    def __getitem__(self, i):  # int -> Scene, slice -> Dataset
        if isinstance(i, slice):
            return self.select(np.arange(len(self))[i])
        part, j = self._locate(int(i))
        return part.scene(part.row(j))

    def __iter__(self) -> Iterator[Scene]:
        for part in self._parts:
            for j in range(len(part)):
                yield part.scene(part.row(j))

    def iter_chunks(self, size: int) -> Iterator[list[Scene]]:
        """The scenes in order, `size` at a time (the last chunk may be smaller)."""
        if size < 1:
            raise ValueError(f"chunk size {size}: must be at least 1")
        it = iter(self)
        while chunk := list(itertools.islice(it, size)):
            yield chunk

    def iter_columns(self) -> Iterator[SceneColumns]:
        """The scenes in order as SceneColumns, a chunk of the store at a time (no scene is
        built: what a summary of a large dataset reads)."""
        for part in self._parts:
            starts = part.store.starts
            if part.rows is None:
                for b in range(len(starts) - 1):
                    yield part.store.columns(b)
                continue
            which = np.searchsorted(starts, part.rows, side="right") - 1  # each row's chunk
            for run in _runs(which):
                b = int(which[run[0]])
                yield part.store.columns(b).take(part.rows[run] - starts[b])

    def select(self, idx: Sequence[int] | np.ndarray) -> Dataset:
        """The scenes at the indices `idx` (in range, any order), as a Dataset."""
        idx = np.asarray(idx, np.int64)
        which = np.searchsorted(self._ends, idx, side="right")  # the part of each index
        parts = []
        for run in _runs(which):
            k = int(which[run[0]])
            start = int(self._ends[k - 1]) if k else 0
            parts.append(self._parts[k].select(idx[run] - start))
        return Dataset(parts)

    def where(self, keep: Callable[[str], bool]) -> Dataset:
        """The scenes whose scene id `keep` accepts (read from the ids alone, not decoded)."""
        ids = self.scene_ids()
        return self.select([i for i, sid in enumerate(ids) if keep(sid)])

    def scene_ids(self) -> list[str]:
        return self._column("scene_id")

    def digests(self) -> list[str]:
        """The scenes' content digests (`mpbench.data.identity`), read from the stores alone."""
        return self._column("digest")

    def _column(self, name: str) -> list:
        """One scalar column of the scenes held, in order, read from the stores alone."""
        out: list = []
        for part in self._parts:
            values = part.store.column(name)
            out += values if part.rows is None else [values[r] for r in part.rows]
        return out

    def __reduce__(self):
        return (_reopen, ([str(p.store.path) for p in self._parts], [p.rows for p in self._parts]))

    def __repr__(self) -> str:
        return f"Dataset({len(self):,} scenes in {len(self._parts)} store(s))"


def _runs(keys: np.ndarray) -> list[np.ndarray]:
    """The positions of `keys`, cut where the key changes: [[0, 1], [2], [3, 4, 5]]."""
    cuts = np.flatnonzero(np.diff(keys)) + 1
    return [run for run in np.split(np.arange(len(keys)), cuts) if len(run)]


def _reopen(paths: list[str], rows: list[np.ndarray | None]) -> Dataset:
    parts = []
    for path, r in zip(paths, rows, strict=True):
        store = open_store(Path(path))
        if isinstance(store, str):
            raise MpbenchError(f"cache store {path}: {store}")
        parts.append(_Part(store, r))
    return Dataset(parts)


def concat(parts: Sequence[Sequence[Scene]]) -> Sequence[Scene]:
    """Several sequences of scenes as one: a Dataset if all are, else a list."""
    if all(isinstance(p, Dataset) for p in parts):
        return Dataset.concat(parts)  # type: ignore[arg-type]
    return [s for p in parts for s in p]


def iter_columns(scenes: Sequence[Scene], size: int) -> Iterator[SceneColumns]:
    """`scenes` as SceneColumns: a Dataset's read from its store, a list's `size` at a time."""
    if isinstance(scenes, Dataset):
        yield from scenes.iter_columns()
        return
    for chunk in chunks(scenes, size):
        yield SceneColumns.of_scenes(chunk)


def chunks(scenes: Sequence[Scene], size: int) -> Iterator[Sequence[Scene]]:
    """`scenes` `size` at a time: a Dataset's own chunks, or slices of a list."""
    if isinstance(scenes, Dataset):
        yield from scenes.iter_chunks(size)
        return
    for i in range(0, len(scenes), size):
        yield scenes[i : i + size]
