"""Argoverse 1 forecasting CSVs (`TIMESTAMP,TRACK_ID,OBJECT_TYPE,X,Y,CITY_NAME`) -> Scene.

Steps are the file's sorted unique timestamps, as the official argoverse-api indexes them: the first
20 are observed and the last 30 the future; a test-split file has only the 20 observed. Every track
is kept, with a validity mask.

Speed: pyarrow's CSV reader costs ~0.3 ms a call before it reads a byte, more than the parsing of
a whole 90 kB sequence, so bulk loads parse a batch of files as one CSV (`parse_av1_batch`) and cut
it by row counts; each file is then a few vectorised numpy calls, with no per-track Python loop. A
batch that does not parse cleanly falls back to file-by-file parsing, which names the bad file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

from mpbench.core.errors import DataError
from mpbench.core.scene import NO_CATEGORY, Scene
from mpbench.data.bulk import LoadOptions, LoadResult, load_files
from mpbench.data.sources import register_source

T_OBS = 20  #: observed steps
T_FUT = 30  #: future steps (absent in the test split)
DT = 0.1  #: nominal step, seconds (10 Hz)
CITIES = ("MIA", "PIT", "SYN")  #: SYN: the synthetic world, written in this format by mpbench
OBJECT_TYPES = ("AGENT", "AV", "OTHERS")
COLUMNS = ("TIMESTAMP", "TRACK_ID", "OBJECT_TYPE", "X", "Y", "CITY_NAME")
HEADER = ",".join(COLUMNS).encode()

_DICT = pa.dictionary(pa.int32(), pa.string())
_CONVERT = pacsv.ConvertOptions(
    column_types={
        "TIMESTAMP": pa.float64(),
        "X": pa.float64(),
        "Y": pa.float64(),
        "TRACK_ID": _DICT,
        "OBJECT_TYPE": _DICT,
        "CITY_NAME": _DICT,
    },
    include_columns=list(COLUMNS),
    null_values=[""],  # not pyarrow's default list, which reads "nan" as a missing value
    strings_can_be_null=False,
)
#: One block holds a whole batch, so each dictionary column comes as one chunk.
_READ = pacsv.ReadOptions(use_threads=False, block_size=1 << 27)
_BATCH_PARSE = pacsv.ParseOptions(quote_char=False, ignore_empty_lines=False)


def scene_id_of(name: str) -> str:
    """Argoverse 1 names a sequence by its file stem: `.../data/1234.csv` -> "1234"."""
    base = name.replace("\\", "/").rsplit("/", 1)[-1]
    return base[:-4] if base.lower().endswith(".csv") else base


class _Columns:
    """A parsed table's columns as numpy: floats, and dictionary codes with their values."""

    def __init__(self, table: pa.Table):
        table = table.combine_chunks()
        self.ts = table["TIMESTAMP"].to_numpy()
        self.x = table["X"].to_numpy()
        self.y = table["Y"].to_numpy()
        self.nulls = {c: table[c].null_count for c in COLUMNS if table[c].null_count}
        self.codes, self.values = {}, {}
        for c in ("TRACK_ID", "OBJECT_TYPE", "CITY_NAME"):
            arr = table[c].chunk(0) if table[c].num_chunks else pa.array([], _DICT)
            self.codes[c] = arr.indices.to_numpy(zero_copy_only=False)
            self.values[c] = np.asarray(arr.dictionary.to_pylist(), dtype=str)


def _read(name: str, data: bytes) -> pa.Table:
    try:
        return pacsv.read_csv(pa.py_buffer(data), read_options=_READ, convert_options=_CONVERT)
    except pa.ArrowInvalid as e:
        msg = str(e).splitlines()[0]
        if "conversion error" in msg:
            col = _column_of(msg, _header(data))
            value = msg.rsplit("invalid value", 1)[-1].strip(" :")
            raise DataError(name, "non-numeric value", f"non-numeric {col} value {value}") from None
        raise DataError(name, "malformed CSV", f"malformed CSV: {msg}") from None


def _header(data: bytes) -> list[str]:
    return data.split(b"\n", 1)[0].decode("utf-8", "replace").strip().split(",")


def _column_of(arrow_msg: str, header: list[str]) -> str:
    """Name the column in pyarrow's "In CSV column #3: ..." message."""
    try:
        return header[int(arrow_msg.split("#", 1)[1].split(":", 1)[0])]
    except (IndexError, ValueError):
        return "a"


def parse_av1_csv(name: str, data: bytes) -> Scene:
    """Parse one Argoverse 1 forecasting CSV (its raw bytes) into a Scene; DataError if unusable."""
    if not data or data.isspace():
        raise DataError(name, "empty file")
    missing = [c for c in COLUMNS if c not in _header(data)]
    if missing:
        raise DataError(name, "missing columns", f"missing column(s) {', '.join(missing)}")
    body = data.find(b"\n") + 1
    if body == 0 or data[body:].isspace() or body == len(data):
        raise DataError(name, "empty file", "no rows below the header")
    cols = _Columns(_read(name, data))
    return _scene(name, cols, slice(0, len(cols.x)))


def parse_av1_batch(items: list[tuple[str, bytes]]) -> list[Scene | DataError]:
    """Parse many CSVs with one pyarrow call; the same results as `parse_av1_csv` on each.

    The batch is parsed with quoting off and empty lines kept, so every newline ends exactly one
    row and the row counts cut the table back into files. Files with another header, or with
    quotes, take the one-file path; so does the whole batch if it does not parse cleanly.
    """
    out: list[Scene | DataError | None] = [None] * len(items)
    parts, rows, slots = [HEADER, b"\n"], [], []
    for i, (_, data) in enumerate(items):
        start = data.find(b"\n") + 1
        if start == 0 or data[:start].rstrip() != HEADER or b'"' in data:
            continue
        body = memoryview(data)[start:]
        n = data.count(b"\n", start)
        parts.append(body)
        if not data.endswith(b"\n"):
            parts.append(b"\n")
            n += 1
        rows.append(n)
        slots.append(i)
    if slots:
        try:
            table = pacsv.read_csv(
                pa.py_buffer(b"".join(parts)),
                read_options=_READ,
                parse_options=_BATCH_PARSE,
                convert_options=_CONVERT,
            )
            cols = _Columns(table)
            ok = not cols.nulls and len(cols.x) == sum(rows)
        except pa.ArrowInvalid:
            ok = False  # something in the batch is bad: let each file speak for itself
        if ok:
            ends = np.cumsum(rows)
            for i, end, n in zip(slots, ends, rows, strict=True):
                try:
                    out[i] = _scene(items[i][0], cols, slice(int(end - n), int(end)))
                except DataError as e:
                    out[i] = e
    for i, (name, data) in enumerate(items):
        if out[i] is None:
            try:
                out[i] = parse_av1_csv(name, data)
            except DataError as e:
                out[i] = e
    return out  # type: ignore[return-value]


def _local(codes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Renumber dictionary codes by first appearance: (local codes (N,), global code per local)."""
    uniq, first, inverse = np.unique(codes, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return rank[inverse], uniq[order]


def _city(name: str, cols: _Columns, rows: slice) -> str:
    """The one city of a file's rows, a known one."""
    city_code = cols.codes["CITY_NAME"][rows]
    if city_code.min() != city_code.max():
        names = ", ".join(sorted(cols.values["CITY_NAME"][np.unique(city_code)]))
        raise DataError(name, "mixed cities", f"mixed cities in one file: {names}")
    city = str(cols.values["CITY_NAME"][city_code[0]])
    if city not in CITIES:
        raise DataError(name, "unknown city", f"unknown city {city!r} (known: {', '.join(CITIES)})")
    return city


def _finite(name: str, ts: np.ndarray, x: np.ndarray, y: np.ndarray) -> None:
    """Every position and timestamp finite."""
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        n_bad = int((~(np.isfinite(x) & np.isfinite(y))).sum())
        raise DataError(name, "non-finite position", f"{n_bad} NaN or inf X/Y value(s)")
    if not np.isfinite(ts).all():
        raise DataError(name, "non-finite timestamp", "NaN or inf TIMESTAMP value(s)")


def _steps(name: str, ts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The file's sorted unique timestamps (T_OBS, or T_OBS + T_FUT of them) and each row's
    step among them."""
    timestamps, step = np.unique(ts, return_inverse=True)
    n_steps = len(timestamps)
    if n_steps < T_OBS:
        raise DataError(
            name, "too few timestamps", f"{n_steps} timestamps, fewer than the {T_OBS} observed"
        )
    if n_steps not in (T_OBS, T_OBS + T_FUT):
        raise DataError(
            name,
            "unexpected step count",
            f"{n_steps} timestamps (Argoverse 1 has {T_OBS + T_FUT}, or {T_OBS} in the test split)",
        )
    return timestamps, step


def _tracks(
    name: str, cols: _Columns, rows: slice, step: np.ndarray, n_steps: int
) -> tuple[np.ndarray, np.ndarray]:
    """Each row's track (numbered by first appearance) and the track ids; one row per track
    and step."""
    agent, track_codes = _local(cols.codes["TRACK_ID"][rows])
    track_ids = cols.values["TRACK_ID"][track_codes]
    n_agents = len(track_ids)
    if np.bincount(agent * n_steps + step, minlength=n_agents * n_steps).max() > 1:
        raise DataError(name, "duplicate rows", "a track has two rows at the same timestamp")
    return agent, track_ids


def _object_types(
    name: str, cols: _Columns, rows: slice, agent: np.ndarray, n_agents: int
) -> np.ndarray:
    """(n_agents,) each track's OBJECT_TYPE: a known one, the same on all its rows."""
    type_code = cols.codes["OBJECT_TYPE"][rows]
    type_names = cols.values["OBJECT_TYPE"]
    present = np.bincount(type_code, minlength=len(type_names)) > 0
    unknown = sorted(set(type_names[present]) - set(OBJECT_TYPES))
    if unknown:
        raise DataError(name, "unknown object type", f"unknown OBJECT_TYPE {str(unknown[0])!r}")
    # One type per track: a (track, type) pair per track, never two.
    n_types = len(type_names)
    pairs = np.bincount(agent * n_types + type_code, minlength=n_agents * n_types)
    pairs = pairs.reshape(n_agents, n_types)
    if ((pairs > 0).sum(axis=1) != 1).any():
        raise DataError(name, "inconsistent object type", "a track changes OBJECT_TYPE")
    return type_names[pairs.argmax(axis=1)]


def _roles(name: str, object_types: np.ndarray) -> tuple[int, int]:
    """(focal, av): the one AGENT track, and the AV track (-1 if none; never two)."""
    agents = np.flatnonzero(object_types == "AGENT")
    if len(agents) != 1:
        kind = "no AGENT track" if len(agents) == 0 else "several AGENT tracks"
        raise DataError(name, kind, f"{len(agents)} AGENT tracks (need exactly one)")
    avs = np.flatnonzero(object_types == "AV")
    if len(avs) > 1:
        raise DataError(name, "several AV tracks", f"{len(avs)} AV tracks (at most one)")
    return int(agents[0]), (int(avs[0]) if len(avs) else -1)


def _scene(name: str, cols: _Columns, rows: slice) -> Scene:
    """The Scene of one file's `rows` of a parsed table, after every check of the format."""
    if rows.stop == rows.start:
        raise DataError(name, "empty file", "no rows below the header")
    if cols.nulls:
        col, n = next(iter(cols.nulls.items()))
        raise DataError(name, "missing value", f"{n} empty {col} value(s)")
    city = _city(name, cols, rows)
    ts, x, y = cols.ts[rows], cols.x[rows], cols.y[rows]
    _finite(name, ts, x, y)
    timestamps, step = _steps(name, ts)
    n_steps = len(timestamps)
    agent, track_ids = _tracks(name, cols, rows, step, n_steps)
    n_agents = len(track_ids)
    object_types = _object_types(name, cols, rows, agent, n_agents)
    focal, av = _roles(name, object_types)

    xy = np.full((n_agents, n_steps, 2), np.nan)
    valid = np.zeros((n_agents, n_steps), bool)
    xy[agent, step, 0] = x
    xy[agent, step, 1] = y
    valid[agent, step] = True
    if not valid[focal, T_OBS - 1]:
        raise DataError(
            name, "focal agent unobserved", "the AGENT has no position at the last observed step"
        )
    return Scene(
        source="av1",
        scene_id=scene_id_of(name),
        city=city,
        xy=xy,
        valid=valid,
        t_obs=T_OBS,
        track_ids=track_ids,
        object_types=object_types,
        categories=np.full(n_agents, NO_CATEGORY, np.int8),
        focal=focal,
        av=av,
        timestamps=timestamps,
        dt=DT,
    )


@register_source("av1", "av1:PATH")
def load_av1(arg: str, opts: LoadOptions) -> LoadResult:
    """`av1:PATH`: a folder of CSVs (searched recursively), one CSV, or a tar archive of them."""
    return load_files(f"av1:{arg}", "av1", Path(arg), ".csv", parse_av1_batch, opts)
