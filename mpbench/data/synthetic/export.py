"""Synthetic scenes as Argoverse 1 forecasting CSVs, and the world's map as Argoverse 1 map files,
so that the real loaders and map backend can be exercised on any number of files.

CSVs: `TIMESTAMP,TRACK_ID,OBJECT_TYPE,X,Y,CITY_NAME`, one row per valid (track, step), rows by
timestamp and, within one, by track order (so the first appearance order, which the parser keeps,
is the scene's); floats at full precision (the shortest text that reads back to the same
float64); one file per scene, named `<scene_id>.csv`. Parsed back by `mpbench.data.av1`, a scene
equals the original but for `source` ("av1") and `map_ref` (None). `write_in_parts` writes many
files across processes for this and the Argoverse 2 export (`export_av2`).
"""

from __future__ import annotations

import io
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
from tqdm import tqdm

from mpbench.core.env import usable_cores
from mpbench.core.scene import Scene
from mpbench.core.workers import process_pool
from mpbench.data.av1 import HEADER
from mpbench.data.synthetic.world import build_world

#: The synthetic city's number in Argoverse 1 map file names (the real ones are 10314 and 10316).
SYN_CITY_ID = 10000
_WRITE = pacsv.WriteOptions(include_header=False, quoting_style="none")
PARALLEL_FROM = 200  #: scenes; fewer are written in-process


def av1_csv_bytes(scene: Scene) -> bytes:
    """One scene as the bytes of an Argoverse 1 CSV."""
    step, agent = np.nonzero(scene.valid.T)  # sorted by step, then by agent
    xy = scene.xy[agent, step]
    a = agent.astype(np.int32)
    table = pa.table(
        {
            "TIMESTAMP": scene.timestamps[step],
            "TRACK_ID": pa.DictionaryArray.from_arrays(a, pa.array(scene.track_ids.astype(str))),
            "OBJECT_TYPE": pa.DictionaryArray.from_arrays(
                a, pa.array(scene.object_types.astype(str))
            ),
            "X": xy[:, 0],
            "Y": xy[:, 1],
            "CITY_NAME": pa.DictionaryArray.from_arrays(
                np.zeros(len(a), np.int32), pa.array([scene.city])
            ),
        }
    )
    buf = io.BytesIO()
    buf.write(HEADER + b"\n")
    pacsv.write_csv(table, buf, _WRITE)
    return buf.getvalue()


def _write(scenes: list[Scene], folder: Path) -> list[Path]:
    paths = []
    for s in scenes:
        path = folder / f"{s.scene_id}.csv"
        path.write_bytes(av1_csv_bytes(s))
        paths.append(path)
    return paths


def write_av1_csvs(
    scenes: list[Scene], folder: Path, workers: int | None = None, progress: bool = False
) -> list[Path]:
    """Write each scene as `folder/<scene_id>.csv` (the folder is created); their paths, in order.

    Many scenes are written across `workers` processes (None: every core)."""
    return write_in_parts(_write, scenes, folder, workers, progress)


def write_in_parts(
    write: Callable[[list[Scene], Path], list[Path]],
    scenes: list[Scene],
    folder: Path,
    workers: int | None = None,
    progress: bool = False,
) -> list[Path]:
    """`write(part, folder)` over parts of `scenes` (the folder is created), across `workers`
    processes (None: every core) when there are PARALLEL_FROM or more, with a progress bar on
    stderr if `progress` and it is a terminal; the paths written, in the scenes' order."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    workers = min(workers or usable_cores(), max(1, len(scenes) // (PARALLEL_FROM // 2)))
    serial = workers <= 1 or len(scenes) < PARALLEL_FROM
    size = PARALLEL_FROM // 4 if serial else -(-len(scenes) // (4 * workers))
    parts = [scenes[i : i + size] for i in range(0, len(scenes), size)]
    bar = tqdm(total=len(scenes), unit="scene", disable=None if progress else True, leave=False)
    out: list[Path] = []
    try:
        if serial:
            for part in parts:
                out += write(part, folder)
                bar.update(len(part))
        else:
            with process_pool(workers) as pool:
                for paths in pool.map(write, parts, [folder] * len(parts)):
                    out += paths
                    bar.update(len(paths))
    finally:
        bar.close()
    return out


def av1_map_transform(world_seed: int = 0) -> np.ndarray:
    """(3, 3) the `npyimage_to_city_se2` matrix of world `world_seed`'s raster: city -> image.

    The raster's pixel centres lie on integer city points, so argoverse-api's rule (round the
    city point, then apply the matrix and truncate) lands in the pixel that holds the point."""
    m = build_world(world_seed).map.city_to_pixel.copy()
    m[:2, 2] -= 0.5
    return m


def write_av1_map(folder: Path, world_seed: int = 0, centerlines: bool = True) -> None:
    """World `world_seed`'s raster, transform and (if `centerlines`) vector map, as Argoverse 1
    map files for the city SYN in `folder`, readable by `mpbench.maps.av1.load_av1_maps`."""
    from mpbench.maps.av1 import write_av1_map as write_map

    m = build_world(world_seed).map
    lines = m.centerlines if centerlines else ()
    write_map(Path(folder), m.city, SYN_CITY_ID, m.raster, av1_map_transform(world_seed), lines)


def export_av1(spec: str, split: str, options, out: Path) -> str:
    """A synthetic source's scenes as `out/data/<scene_id>.csv` and its world's map as
    `out/map_files/` (Argoverse 1's own layout); a one-line summary. `exports.export_scenes`
    checks the arguments first."""
    from mpbench.data.sources import load_source
    from mpbench.data.synthetic.source import parse_options

    world = parse_options(spec.partition(":")[2]).world
    scenes = load_source(spec, split, options).scenes
    paths = write_av1_csvs(scenes, Path(out) / "data", options.workers, options.progress)
    write_av1_map(Path(out) / "map_files", world)
    return (
        f"wrote {len(paths):,} Argoverse 1 CSVs to {Path(out) / 'data'} and the map of world "
        f"{world} to {Path(out) / 'map_files'}: read them with av1:{Path(out) / 'data'} and "
        f"--map av1:{Path(out) / 'map_files'}"
    )
