"""The on-disk store of parsed scenes: Arrow IPC files any Arrow reader opens.

A store is a folder (`SceneCache.path(key)`):

- `scenes.arrow`: an Arrow IPC file, one row per scene, one record batch per chunk of
  CHUNK_SCENES scenes written as they are parsed (so a parse holds one chunk, never the
  dataset). Scalars per scene: source, scene_id, city, map_ref (null if none), t_obs,
  n_agents (A), n_steps (T), focal, av, dt. Lists per scene, whose offsets are the per-scene
  offsets into flat arrays: timestamps (T float64 s), track_id, object_type (A str),
  category (A int8), xy (A*T points of [x, y] float64 metres, city frame, agent-major:
  agent a at step t is point a*T + t; NaN where not valid), valid (A*T bool); and digest, the
  scene's content digest (`mpbench.data.identity`), what identifies it whatever its file.
- `rejected.arrow`: the files the parse skipped (path, kind, reason).
- `store.json`: format, counts, byte sizes, source and creation time; written last, so a store
  without it is unfinished. A store is built in a temporary folder and renamed into place;
  meanwhile its writer holds the lock WRITER_LOCK in that folder (`mpbench.core.locks`), which
  `mpbench cache prune` never removes a folder under.
- `used.json`: the last open (`mark_used`), rewritten atomically on every open; the only file
  of a store that changes, read by `mpbench cache list|prune`.

Opening is O(1) in memory: it reads the file's footer and one small column. A record batch is
read from the file when a scene of it is asked for and decoded once (`Chunk`); its scenes'
arrays are read-only views of it, and its memory goes with the last of them. The files are read,
not memory-mapped: pages a map has touched count in the process's resident set until it exits,
so one pass over a 7 GB store would show 7 GB resident.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pyarrow as pa

from mpbench.core.atomic import atomic_write_json, umask_mode
from mpbench.core.errors import DataError, MpbenchError
from mpbench.core.locks import Lock, acquire
from mpbench.core.scene import Scene, Timing

#: Bump when the files' layout or meaning changes: a store of another format is rebuilt.
STORE_FORMAT = 3  #: 1 was the folder of .npy arrays; 2 had no digest column
CHUNK_SCENES = 1024  #: scenes per record batch: what a parse holds before writing
SCENES, REJECTED, META, USED = "scenes.arrow", "rejected.arrow", "store.json", "used.json"
WRITER_LOCK = ".writer.lock"  #: held in the temporary folder of a store being written
ASCII_END = 128

_STR_LIST = pa.list_(pa.string())
SCHEMA = pa.schema(
    [
        ("source", pa.string()),
        ("scene_id", pa.string()),
        ("city", pa.string()),
        ("map_ref", pa.string()),
        ("t_obs", pa.int32()),
        ("n_agents", pa.int32()),
        ("n_steps", pa.int32()),
        ("focal", pa.int32()),
        ("av", pa.int32()),
        ("dt", pa.float64()),
        ("timestamps", pa.list_(pa.float64())),
        ("track_id", _STR_LIST),
        ("object_type", _STR_LIST),
        ("category", pa.list_(pa.int8())),
        ("xy", pa.list_(pa.list_(pa.float64(), 2))),
        ("valid", pa.list_(pa.bool_())),
        ("digest", pa.string()),
    ],
    metadata={"mpbench_store_format": str(STORE_FORMAT)},
)
REJECTED_SCHEMA = pa.schema([("path", pa.string()), ("kind", pa.string()), ("reason", pa.string())])


def _offsets(counts: list[int]) -> pa.Array:
    return pa.array(np.concatenate([[0], np.cumsum(counts, dtype=np.int64)]).astype(np.int32))


def _list(counts: list[int], values) -> pa.Array:
    return pa.ListArray.from_arrays(_offsets(counts), values)


def encode(scenes: list[Scene]) -> pa.RecordBatch:
    """A chunk of scenes -> one record batch of SCHEMA."""
    cat = np.concatenate
    agents = [s.n_agents for s in scenes]
    steps = [s.xy.shape[1] for s in scenes]
    cells = [a * t for a, t in zip(agents, steps, strict=True)]
    points = cat([s.xy.reshape(-1) for s in scenes]).astype(np.float64, copy=False)
    columns = {
        "source": pa.array([s.source for s in scenes], pa.string()),
        "scene_id": pa.array([s.scene_id for s in scenes], pa.string()),
        "city": pa.array([s.city for s in scenes], pa.string()),
        "map_ref": pa.array([s.map_ref for s in scenes], pa.string()),
        "t_obs": pa.array([s.t_obs for s in scenes], pa.int32()),
        "n_agents": pa.array(agents, pa.int32()),
        "n_steps": pa.array(steps, pa.int32()),
        "focal": pa.array([s.focal for s in scenes], pa.int32()),
        "av": pa.array([s.av for s in scenes], pa.int32()),
        "dt": pa.array([s.dt for s in scenes], pa.float64()),
        "timestamps": _list(steps, pa.array(cat([s.timestamps for s in scenes]), pa.float64())),
        "track_id": _list(agents, pa.array(cat([s.track_ids for s in scenes]).tolist())),
        "object_type": _list(agents, pa.array(cat([s.object_types for s in scenes]).tolist())),
        "category": _list(agents, pa.array(cat([s.categories for s in scenes]), pa.int8())),
        "xy": _list(cells, pa.FixedSizeListArray.from_arrays(pa.array(points), 2)),
        "valid": _list(cells, pa.array(cat([s.valid.reshape(-1) for s in scenes]), pa.bool_())),
        "digest": pa.array([s.digest for s in scenes], pa.string()),
    }
    return pa.RecordBatch.from_arrays(list(columns.values()), schema=SCHEMA)


def _same_length_ascii(values: pa.StringArray) -> np.ndarray | None:
    """Strings all of one length and ASCII (Argoverse 1's track ids: UUIDs) straight from the
    Arrow buffers, 10x faster than through Python strings; None for any others."""
    n = len(values)
    offsets = np.frombuffer(values.buffers()[1], np.int32, n + 1, values.offset * 4)
    width = int(offsets[1] - offsets[0])
    if values.null_count or width == 0 or offsets[n] - offsets[0] != n * width:
        return None
    if (np.diff(offsets) != width).any():
        return None
    raw = np.frombuffer(values.buffers()[2], np.uint8, n * width, int(offsets[0]))
    if (raw >= ASCII_END).any():
        return None
    # ASCII bytes are their own code points: widen them to numpy's 4-byte characters.
    return raw.astype(np.uint32).view(f"<U{width}")


def _strings(values: pa.Array, few: bool = False) -> np.ndarray:
    """A string array -> numpy str; through its dictionary if it has `few` distinct values
    (object types: 3x faster), else directly (track ids, mostly distinct: 3x faster so)."""
    if not len(values):
        return np.zeros(0, dtype="<U1")
    if not few:
        fast = _same_length_ascii(values)
        return fast if fast is not None else values.to_numpy(zero_copy_only=False).astype(str)
    enc = values.dictionary_encode()
    words = np.asarray(enc.dictionary.to_pylist(), dtype=str)
    return words[enc.indices.to_numpy(zero_copy_only=False)]


class Chunk:
    """One record batch decoded to numpy: the scalars, and the flat arrays with their offsets.
    Floats and categories are views of the batch read; strings and validity are decoded."""

    def __init__(self, batch: pa.RecordBatch):
        col = batch.column
        self.n = batch.num_rows
        self.source = col("source").to_pylist()
        self.scene_id = col("scene_id").to_pylist()
        self.city = col("city").to_pylist()
        self.map_ref = col("map_ref").to_pylist()
        # Python ints for the per-scene scalars and offsets: indexing numpy is slower per scene.
        self.ints = {k: col(k).to_pylist() for k in ("t_obs", "n_agents", "n_steps", "focal", "av")}
        self.dt = col("dt").to_numpy()
        step_off = col("timestamps").offsets.to_numpy()
        self.timestamps = col("timestamps").values.to_numpy()
        self.timings = Timing.of_many(self.timestamps, step_off, self.dt)
        self.step_off = step_off.tolist()
        self.agent_off = col("track_id").offsets.to_pylist()
        self.track_ids = _strings(col("track_id").values)
        self.object_types = _strings(col("object_type").values, few=True)
        self.categories = col("category").values.to_numpy()
        self.cell_off = col("xy").offsets.to_pylist()
        self.xy = col("xy").values.values.to_numpy().reshape(-1, 2)
        self.valid = col("valid").values.to_numpy(zero_copy_only=False)
        self.dt = self.dt.tolist()
        self.digest = col("digest").to_pylist()

    def scene(self, j: int) -> Scene:
        a0, a1 = self.agent_off[j], self.agent_off[j + 1]
        c0, c1 = self.cell_off[j], self.cell_off[j + 1]
        shape = (self.ints["n_agents"][j], self.ints["n_steps"][j])
        scene = Scene(
            source=self.source[j],
            scene_id=self.scene_id[j],
            city=self.city[j],
            xy=self.xy[c0:c1].reshape(*shape, 2),
            valid=self.valid[c0:c1].reshape(shape),
            t_obs=self.ints["t_obs"][j],
            track_ids=self.track_ids[a0:a1],
            object_types=self.object_types[a0:a1],
            categories=self.categories[a0:a1],
            focal=self.ints["focal"][j],
            av=self.ints["av"][j],
            timestamps=self.timestamps[self.step_off[j] : self.step_off[j + 1]],
            dt=self.dt[j],
            map_ref=self.map_ref[j],
        )
        scene.__dict__["timing"] = self.timings[j]  # the cached property, computed per chunk
        scene.__dict__["digest"] = self.digest[j]  # computed once, when the store was written
        return scene


@dataclass(frozen=True)
class SceneColumns:
    """What a summary reads of a chunk of n scenes, as columns: city (n,) str, n_agents,
    t_obs, n_steps (n,) int, dt (n,) float s, timing a Timing of (n,) arrays. From a store's
    columns without building scenes (`StoreFile.columns`), or from scenes (`of_scenes`)."""

    city: list[str]
    n_agents: np.ndarray
    t_obs: np.ndarray
    n_steps: np.ndarray
    dt: np.ndarray
    timing: Timing

    @classmethod
    def of_scenes(cls, scenes: Sequence[Scene]) -> SceneColumns:
        t = [s.timing for s in scenes]
        return cls(
            city=[s.city for s in scenes],
            n_agents=np.array([s.n_agents for s in scenes], np.int64),
            t_obs=np.array([s.t_obs for s in scenes], np.int64),
            n_steps=np.array([s.xy.shape[1] for s in scenes], np.int64),
            dt=np.array([s.dt for s in scenes], np.float64),
            timing=Timing(*(np.array([getattr(x, f) for x in t], np.float64) for f in _TIMING)),
        )

    def take(self, idx: np.ndarray) -> SceneColumns:
        return SceneColumns(
            [self.city[i] for i in idx],
            self.n_agents[idx],
            self.t_obs[idx],
            self.n_steps[idx],
            self.dt[idx],
            self.timing.take(idx),
        )


_TIMING = ("dt", "max_gap", "min_gap", "span")


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


class StoreWriter:
    """Writes one store chunk by chunk into a temporary folder beside `dest`, renamed to `dest`
    by `finish`; on any error (a full disk included) the half-written folder is removed and an
    OSError becomes a one-line MpbenchError naming the store."""

    def __init__(self, dest: Path, source: str):
        self.dest, self.source = Path(dest), source
        self.pending: list[Scene] = []
        self.rejected: list[DataError] = []
        self.n_scenes = 0
        self.tmp: Path | None = None
        self._sink = self._writer = None
        self._lock = None
        try:  # a disk already full fails here, before any scene
            self.dest.parent.mkdir(parents=True, exist_ok=True)
            prefix = f".tmp-{self.dest.name}-"
            self.tmp = Path(tempfile.mkdtemp(dir=self.dest.parent, prefix=prefix))
            self.tmp.chmod(umask_mode(directory=True))
            self._lock = acquire(self.tmp / WRITER_LOCK)  # released as it is renamed or removed
            self._sink = pa.OSFile(str(self.tmp / SCENES), "wb")
            self._writer = pa.ipc.new_file(self._sink, SCHEMA)
        except OSError as e:
            self.abort()
            raise self._failed(e) from None

    def __enter__(self) -> StoreWriter:
        return self

    def __exit__(self, kind, error, tb) -> None:
        if kind is not None:
            self.abort()
            if isinstance(error, OSError):
                raise self._failed(error) from None

    def _failed(self, e: OSError) -> MpbenchError:
        return MpbenchError(
            f"cache store {self.dest}: {e.strerror or e} while writing it; the half-written "
            f"store was removed (free space there, or use --cache-dir elsewhere or --no-cache)"
        )

    def add(self, item: Scene | DataError) -> None:
        if isinstance(item, DataError):
            self.rejected.append(item)
            return
        self.pending.append(item)
        if len(self.pending) >= CHUNK_SCENES:
            self._flush()

    def _flush(self) -> None:
        if self.pending:
            self._writer.write_batch(encode(self.pending))
            self.n_scenes += len(self.pending)
            self.pending = []

    def finish(self) -> Path:
        """Write the rest, the rejections and `store.json`, then rename the store into place
        (replacing a store of the same key that could not be opened)."""
        self._flush()
        self._writer.close()
        self._sink.close()
        rows = [[e.path for e in self.rejected], [e.kind for e in self.rejected]]
        rows.append([e.reason for e in self.rejected])
        with (
            pa.OSFile(str(self.tmp / REJECTED), "wb") as f,
            pa.ipc.new_file(f, REJECTED_SCHEMA) as w,
        ):
            w.write_table(pa.table(rows, schema=REJECTED_SCHEMA))
        meta = {
            "format": STORE_FORMAT,
            "source": self.source,
            "scenes": self.n_scenes,
            "rejected": len(self.rejected),
            "bytes": {n: (self.tmp / n).stat().st_size for n in (SCENES, REJECTED)},
            "created": _now(),
        }
        atomic_write_json(self.tmp / META, meta)
        if self.dest.exists():
            old = self.dest.rename(self.dest.parent / f".old-{self.dest.name}-{os.getpid()}")
            shutil.rmtree(old, ignore_errors=True)
        self._unlock()
        self.tmp.rename(self.dest)
        return self.dest

    def _unlock(self) -> None:
        if isinstance(self._lock, Lock):
            self._lock.release()

    def abort(self) -> None:
        for closing in (self._writer, self._sink):
            if closing is not None:
                with contextlib.suppress(OSError, pa.ArrowException):
                    closing.close()
        self._unlock()
        if self.tmp is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)


#: The columns a summary reads (`StoreFile.columns`), without the tracks.
SUMMARY_COLUMNS = ("n_agents", "t_obs", "n_steps", "dt", "timestamps", "city")


def _reader(path: Path, names: tuple[str, ...] | None = None) -> pa.ipc.RecordBatchFileReader:
    """A reader of `path` that reads record batches from the file when asked for (not a
    memory map: pages a map has touched stay in the process's resident set, so a pass over a
    7 GB store would hold 7 GB), of the columns `names` alone (None: all)."""
    options = None
    if names is not None:
        options = pa.ipc.IpcReadOptions(included_fields=[SCHEMA.get_field_index(n) for n in names])
    return pa.ipc.open_file(pa.OSFile(str(path)), options=options)


@dataclass
class StoreFile:
    """An opened store: a reader of its scenes, the row each record batch starts at, and its
    rejections. A chunk is read from the file when asked for, and its memory is freed with the
    last scene that uses it; column scans (scene ids, summaries) read those columns alone."""

    path: Path
    meta: dict
    reader: pa.ipc.RecordBatchFileReader
    starts: np.ndarray  #: (n_chunks + 1,) int64: the first row of each chunk, then the total
    rejected: list[DataError]
    _column_readers: dict = field(default_factory=dict, repr=False)

    def __len__(self) -> int:
        return int(self.starts[-1])

    def chunk(self, i: int) -> Chunk:
        return Chunk(self.reader.get_batch(i))

    def reader_of(self, names: tuple[str, ...]) -> pa.ipc.RecordBatchFileReader:
        """A reader of these columns alone (one per set of columns, kept)."""
        if names not in self._column_readers:
            self._column_readers[names] = _reader(self.path / SCENES, names)
        return self._column_readers[names]

    def columns(self, i: int) -> SceneColumns:
        """Chunk `i`'s SceneColumns, read from its columns alone (no scene is built)."""
        col = self.reader_of(SUMMARY_COLUMNS).get_batch(i).column
        ints = {k: col(k).to_numpy().astype(np.int64) for k in ("n_agents", "t_obs", "n_steps")}
        dt = col("dt").to_numpy()
        ts = col("timestamps")
        timing = Timing.columns(ts.values.to_numpy(), ts.offsets.to_numpy(), dt)
        return SceneColumns(city=col("city").to_pylist(), dt=dt, timing=timing, **ints)

    def column(self, name: str) -> list:
        """One scalar column of every scene (as scene ids, for a split), chunk by chunk."""
        reader = self.reader_of((name,))
        batches = (reader.get_batch(i) for i in range(reader.num_record_batches))
        return [v for b in batches for v in b.column(name).to_pylist()]


def read_meta(path: Path) -> dict | str:
    """A store's `store.json`, or why there is none to read."""
    try:
        meta = json.loads((Path(path) / META).read_text())
    except FileNotFoundError:
        return f"unfinished (no {META})"
    except (OSError, ValueError) as e:
        return f"unreadable ({META}: {type(e).__name__})"
    return meta if isinstance(meta, dict) else f"unreadable ({META} is not an object)"


def open_store(path: Path) -> StoreFile | str:
    """The store at `path`, or why it cannot be used (then it is rebuilt): unfinished, of
    another format, truncated or unreadable. (Its files are never changed in place: writes
    and prunes replace or unlink, so a reader that has it open reads on.)"""
    path = Path(path)
    meta = read_meta(path)
    if isinstance(meta, str):
        return meta
    if meta.get("format") != STORE_FORMAT:
        return f"of format {meta.get('format')}, this mpbench reads format {STORE_FORMAT}"
    try:
        for name, size in meta["bytes"].items():
            have = (path / name).stat().st_size
            if have != size:
                return f"truncated ({name} has {have:,} of its {size:,} bytes)"
        reader = _reader(path / SCENES)
        small = _reader(path / SCENES, ("dt",))
        counts = [small.get_batch(i).num_rows for i in range(small.num_record_batches)]
        rej = _reader_all(path / REJECTED)
    except (OSError, KeyError, TypeError, AttributeError, pa.ArrowInvalid) as e:
        return f"unreadable ({str(e).splitlines()[0] if str(e) else type(e).__name__})"
    if not reader.schema.equals(SCHEMA) or sum(counts) != meta.get("scenes"):
        return "unreadable (its scenes do not match store.json)"
    columns = (rej[c].to_pylist() for c in REJECTED_SCHEMA.names)
    rejected = [DataError(*r) for r in zip(*columns, strict=True)]
    starts = np.concatenate([[0], np.cumsum(counts, dtype=np.int64)])
    return StoreFile(path, meta, reader, starts, rejected, {("dt",): small})


def _reader_all(path: Path) -> pa.Table:
    with pa.OSFile(str(path)) as f:
        return pa.ipc.open_file(f).read_all()


def last_used(path: Path) -> str | None:
    """When the store at `path` was last opened (ISO 8601, UTC), None if never recorded."""
    try:
        used = json.loads((Path(path) / USED).read_text())
    except (OSError, ValueError):
        return None
    return used.get("last_used") if isinstance(used, dict) else None


def mark_used(path: Path) -> None:
    """Record that the store at `path` was opened now (for `mpbench cache`); a cache folder
    that cannot be written (shared, read-only) only loses this record."""
    with contextlib.suppress(OSError):
        atomic_write_json(Path(path) / USED, {"last_used": _now()})
