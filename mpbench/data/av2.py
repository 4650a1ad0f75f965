"""Argoverse 2 motion-forecasting scenarios: one `scenario_<id>.parquet` file -> one `Scene`.

A scenario file holds one row per (track, timestep): 110 steps at 10 Hz (50 observed, 60 future),
or only the 50 observed steps in the test split. Parsing uses pyarrow and numpy only (no pandas)
and checks the file, so a bad one fails as a one-line `DataError`, never a library traceback.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from mpbench.core.errors import DataError
from mpbench.core.scene import FOCAL_TRACK, TRACK_FRAGMENT, Scene
from mpbench.data.bulk import LoadOptions, LoadResult, load_files, per_file
from mpbench.data.sources import register_source

T_OBS = 50  #: observed steps
T_FUT = 60  #: future steps (absent in the test split)
DT = 0.1  #: seconds per step
SCENARIO_GLOB = "scenario_*.parquet"
MAP_GLOB = "log_map_archive_*.json"
MAP_LAYERS = ("drivable_areas", "lane_segments")
AV_TRACK_ID = "AV"
NS_PER_S = 1e9
#: The dataset's cities, and "synthetic": the synthetic world, written in this format by mpbench
#: (`mpbench data export --format av2`).
CITIES = frozenset(
    {"austin", "boston", "dearborn", "miami", "pittsburgh", "palo-alto", "washington-dc"}
    | {"synthetic"}
)

#: The columns read, with the type each is cast to (heading and velocities are not used).
COLUMNS = {
    "track_id": pa.string(),
    "object_type": pa.string(),
    "object_category": pa.int64(),
    "timestep": pa.int64(),
    "position_x": pa.float64(),
    "position_y": pa.float64(),
    "scenario_id": pa.string(),
    "city": pa.string(),
    "focal_track_id": pa.string(),
    "start_timestamp": pa.float64(),
    "end_timestamp": pa.float64(),
    "num_timestamps": pa.int64(),
}
SCHEMA = pa.schema(list(COLUMNS.items()))
#: Columns holding one value for the whole scenario.
SCENARIO_COLUMNS = (
    "scenario_id",
    "city",
    "focal_track_id",
    "start_timestamp",
    "end_timestamp",
    "num_timestamps",
)


def _brief(e: Exception) -> str:
    """A library error's first line, for a one-line reason."""
    return (str(e).strip().splitlines() or [type(e).__name__])[0]


def _read_table(name: str, data: bytes) -> pa.Table:
    """The required columns of the parquet bytes, cast to `SCHEMA`."""
    try:  # ParquetFile.read: the footer parsed once, and half the time of pq.read_table
        file = pq.ParquetFile(pa.BufferReader(data))
        names = set(file.schema_arrow.names)
        missing = [c for c in COLUMNS if c not in names]
        if missing:
            raise DataError(name, "missing columns", f"missing columns: {', '.join(missing)}")
        table = file.read(columns=list(COLUMNS))
    except (pa.ArrowInvalid, OSError) as e:
        raise DataError(
            name, "corrupt parquet", f"not a readable parquet file ({_brief(e)})"
        ) from None
    try:
        table = table.select(list(COLUMNS)).cast(SCHEMA)
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError, TypeError) as e:
        raise DataError(
            name, "bad column type", f"a column has the wrong type ({_brief(e)})"
        ) from None
    if table.num_rows == 0:
        raise DataError(name, "empty table", "the scenario has no rows")
    nulls = [c for c in COLUMNS if table[c].null_count]
    if nulls:
        raise DataError(name, "null values", f"null values in: {', '.join(nulls)}")
    return table


def _single(name: str, table: pa.Table, column: str):
    """The one value `column` holds throughout the table, as a Python scalar."""
    values = pc.unique(table[column])
    if len(values) != 1:
        shown = ", ".join(map(str, values.to_pylist()[:3]))
        raise DataError(
            name, "mixed scenario", f"{len(values)} different {column} values ({shown}, ...)"
        )
    return values[0].as_py()


def _timestamps(name: str, start_ns: float, end_ns: float, num: int, t: int) -> np.ndarray:
    """(t,) float64 seconds: the first t of linspace(start, end, num), as av2-api builds them."""
    if num < t or num < 2 or not np.isfinite([start_ns, end_ns]).all() or end_ns <= start_ns:
        raise DataError(
            name,
            "bad timestamps",
            f"start {start_ns} ns, end {end_ns} ns, num_timestamps {num} for {t} steps",
        )
    step_s = (end_ns - start_ns) / (num - 1) / NS_PER_S  # offsets first: 3e17 ns loses digits
    return start_ns / NS_PER_S + np.arange(t) * step_s


def _map_ref(name: str, scenario_id: str) -> str | None:
    """The scenario's `log_map_archive_<id>.json` beside the file, else the folder's only one."""
    folder = pathlib.Path(name).parent
    own = folder / f"log_map_archive_{scenario_id}.json"
    if own.is_file():
        return str(own)
    maps = list(folder.glob(MAP_GLOB)) if folder.is_dir() else []
    return str(maps[0]) if len(maps) == 1 else None


def _check_map(name: str, map_ref: str | None) -> None:
    """The map archive must be a JSON object with the layers the maps module reads."""
    if map_ref is None:
        return
    base = pathlib.Path(map_ref).name
    try:
        archive = json.loads(pathlib.Path(map_ref).read_bytes())
    except (OSError, ValueError) as e:
        raise DataError(name, "corrupt map JSON", f"map {base}: {_brief(e)}") from None
    missing = [k for k in MAP_LAYERS if not isinstance(archive, dict) or k not in archive]
    if missing:
        raise DataError(name, "corrupt map JSON", f"map {base} has no {', '.join(missing)}")


def companion_maps(path: pathlib.Path) -> list[pathlib.Path]:
    """The map archives a scenario file may refer to: part of its cache key."""
    return sorted(path.parent.glob(MAP_GLOB))


def parse_av2_parquet(name: str, data: bytes) -> Scene:
    """One scenario file's bytes -> a Scene (agents in order of first appearance)."""
    table = _read_table(name, data)
    scenario_id, city, focal_id, start_ns, end_ns, num = (
        _single(name, table, c) for c in SCENARIO_COLUMNS
    )
    if city not in CITIES:
        raise DataError(name, "unknown city", f"city {city!r} is not one of {sorted(CITIES)}")

    step = table["timestep"].to_numpy()  # (N,) int64
    if step.min() < 0:
        raise DataError(name, "bad timestep", f"negative timestep {step.min()}")
    t = int(step.max()) + 1
    if t not in (T_OBS, T_OBS + T_FUT):
        raise DataError(name, "wrong step count", f"{t} steps; expected {T_OBS} or {T_OBS + T_FUT}")

    tracks = pc.dictionary_encode(table["track_id"].combine_chunks())  # codes: first appearance
    agent = tracks.indices.to_numpy().astype(np.int64)  # (N,) agent index of each row
    track_ids = np.asarray(tracks.dictionary.to_pylist(), dtype=str)  # (A,)
    n_agents = len(track_ids)
    cell = agent * t + step  # (N,) flat (agent, step) index
    if np.bincount(cell, minlength=n_agents * t).max() > 1:
        raise DataError(name, "duplicate rows", "a (track_id, timestep) pair occurs twice")

    pos = np.stack([table["position_x"].to_numpy(), table["position_y"].to_numpy()], -1)
    if not np.isfinite(pos).all():
        raise DataError(name, "non-finite positions", "NaN or infinite position_x/position_y")
    xy = np.full((n_agents * t, 2), np.nan)  # metres, city frame
    xy[cell] = pos
    valid = np.zeros(n_agents * t, bool)
    valid[cell] = True

    _, first = np.unique(agent, return_index=True)  # (A,) first row of each agent
    category = table["object_category"].to_numpy()
    if category.min() < TRACK_FRAGMENT or category.max() > FOCAL_TRACK:
        raise DataError(
            name, "bad category", f"object_category outside {TRACK_FRAGMENT}..{FOCAL_TRACK}"
        )
    kinds = pc.dictionary_encode(table["object_type"].combine_chunks())
    kind = kinds.indices.to_numpy()
    if (category != category[first][agent]).any() or (kind != kind[first][agent]).any():
        raise DataError(name, "inconsistent track", "a track changes object_type or category")

    hits = np.flatnonzero(track_ids == focal_id)
    if len(hits) == 0:
        raise DataError(name, "no focal track", f"focal_track_id {focal_id!r} has no rows")
    focal = int(hits[0])
    valid = valid.reshape(n_agents, t)
    if not valid[focal, T_OBS - 1]:
        raise DataError(
            name, "focal not observed", f"focal track {focal_id!r} missing at step {T_OBS - 1}"
        )
    av = np.flatnonzero(track_ids == AV_TRACK_ID)
    map_ref = _map_ref(name, scenario_id)
    _check_map(name, map_ref)
    return Scene(
        source="av2",
        scene_id=scenario_id,
        city=city,
        xy=xy.reshape(n_agents, t, 2),
        valid=valid,
        t_obs=T_OBS,
        track_ids=track_ids,
        object_types=np.asarray(kinds.dictionary.to_pylist(), dtype=str)[kind[first]],
        categories=category[first].astype(np.int8),
        focal=focal,
        av=int(av[0]) if len(av) else -1,
        timestamps=_timestamps(name, start_ns, end_ns, num, t),
        dt=DT,
        map_ref=map_ref,
    )


@register_source("av2", "av2:PATH")
def load_av2(arg: str, opts: LoadOptions) -> LoadResult:
    """`av2:PATH`: a folder of `scenario_*.parquet` files (searched recursively), or one."""
    parse = per_file(parse_av2_parquet)
    return load_files(
        f"av2:{arg}",
        "av2",
        pathlib.Path(arg),
        ".parquet",
        parse,
        opts,
        "scenario_*",
        companions=companion_maps,
    )
