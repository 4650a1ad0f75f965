"""Synthetic scenes as Argoverse 2 motion-forecasting scenarios, each with its map archive.

The layout and files are those of the real dataset: `<split>/<id>/scenario_<id>.parquet` and
`<split>/<id>/log_map_archive_<id>.json`. A scenario file has one row per observed (track, step),
grouped by track in the scene's order (for Argoverse 2-length scenes: ids ascending, the AV
last), steps ascending, and the columns, names and types of the real files (`SCHEMA`); heading
and velocity, which the scene does not carry, are taken from its positions (`motion`).
Timestamps are `start_timestamp`, `end_timestamp` (nanoseconds, as float64) and
`num_timestamps`, which the real files space evenly: only scenes on a regular 10 Hz clock (any
length but Argoverse 1's) can be written. As in Argoverse 2's test split, a test scenario holds
its observed steps only (its num_timestamps and end_timestamp still span the whole scene). The
map archive is the world's map around the scene (`av2_map`). Read back by `mpbench.data.av2` and
`--map auto`, a scene equals the original but for `source` ("av2"), `city` ("synthetic") and
`map_ref` (its archive).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from mpbench.core.atomic import atomic_write, atomic_write_text
from mpbench.core.errors import MpbenchError
from mpbench.core.scene import Scene
from mpbench.data.splits import ALL, SPLITS
from mpbench.data.synthetic import libm
from mpbench.data.synthetic.av2_map import archive_box, drivable_area, map_archive_json
from mpbench.data.synthetic.export import write_in_parts
from mpbench.data.synthetic.world import build_world

#: The city the synthetic world is in Argoverse 2 files (`mpbench.maps.cities`: code SYN).
CITY = "synthetic"
NS_PER_S = 1e9
#: Below this speed (m/s) a track's heading is carried over from where it moved (0 if never).
HEADING_MIN_SPEED_MS = 0.5
#: Steps a regular clock may be off its nominal step, seconds: more cannot be written.
CLOCK_TOLERANCE_S = 1e-6
#: The real scenario files' columns, in their order and types.
SCHEMA = pa.schema(
    [
        ("observed", pa.bool_()),
        ("track_id", pa.string()),
        ("object_type", pa.string()),
        ("object_category", pa.int64()),
        ("timestep", pa.int64()),
        ("position_x", pa.float64()),
        ("position_y", pa.float64()),
        ("heading", pa.float64()),
        ("velocity_x", pa.float64()),
        ("velocity_y", pa.float64()),
        ("scenario_id", pa.string()),
        ("start_timestamp", pa.float64()),
        ("end_timestamp", pa.float64()),
        ("num_timestamps", pa.int64()),
        ("focal_track_id", pa.string()),
        ("city", pa.string()),
    ]
)
PARQUET_VERSION = "1.0"  #: the real files' format version (written by pyarrow 7)


def motion(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Heading (A, T) radians and velocity (A, T, 2) m/s of every track where it is valid (0
    elsewhere): velocity by central differences over valid neighbours (one-sided at a run's
    ends, 0 for a lone point), heading its direction, carried over where slower than
    HEADING_MIN_SPEED_MS from the nearest step where it moved faster (0 if it never did)."""
    v, t = scene.valid, scene.timestamps
    a_n, t_n = v.shape
    steps = np.broadcast_to(np.arange(t_n), v.shape)
    back = np.zeros_like(v)
    back[:, 1:] = v[:, 1:] & v[:, :-1]
    ahead = np.zeros_like(v)
    ahead[:, :-1] = v[:, :-1] & v[:, 1:]
    i0, i1 = np.where(back, steps - 1, steps), np.where(ahead, steps + 1, steps)
    rows = np.arange(a_n)[:, None]
    xy = np.nan_to_num(scene.xy)
    span = np.where(i1 > i0, t[i1] - t[i0], 1.0)
    vel = np.where((i1 > i0)[..., None], (xy[rows, i1] - xy[rows, i0]) / span[..., None], 0.0)
    vel[~v] = 0.0
    moving = v & (np.hypot(vel[..., 0], vel[..., 1]) >= HEADING_MIN_SPEED_MS)
    raw = libm.arctan2(vel[..., 1], vel[..., 0])
    # The nearest moving step at or before each step, else the nearest after it.
    before = np.maximum.accumulate(np.where(moving, steps, -1), axis=1)
    after = np.minimum.accumulate(np.where(moving, steps, t_n)[:, ::-1], axis=1)[:, ::-1]
    src = np.where(before >= 0, before, after)
    heading = np.where(src < t_n, raw[rows, np.minimum(src, t_n - 1)], 0.0)
    return np.where(v, heading, 0.0), vel


def scenario_table(scene: Scene, observed_only: bool = False) -> pa.Table:
    """One scene as the table of an Argoverse 2 scenario file (`SCHEMA`); with
    `observed_only`, as a test-split file: its observed steps only."""
    t = scene.timestamps
    steps_dt = np.diff(t)
    if len(t) > 1 and np.abs(steps_dt - scene.dt).max() > CLOCK_TOLERANCE_S:
        raise MpbenchError(
            f"scene {scene.scene_id}: its time steps are not a regular {scene.dt:g} s "
            f"({steps_dt.min():.3f} to {steps_dt.max():.3f} s), which Argoverse 2 files cannot hold"
        )
    valid = scene.valid[:, : scene.t_obs] if observed_only else scene.valid
    agent, step = np.nonzero(valid)  # grouped by track, steps ascending
    heading, vel = motion(scene)
    n = len(agent)

    def same(value, kind: pa.DataType) -> pa.Array:
        return pa.array(np.full(n, value), kind)

    track_ids = scene.track_ids.astype(str)
    columns = {
        "observed": pa.array(step < scene.t_obs),
        "track_id": pa.array(track_ids[agent]),
        "object_type": pa.array(scene.object_types.astype(str)[agent]),
        "object_category": pa.array(scene.categories.astype(np.int64)[agent]),
        "timestep": pa.array(step.astype(np.int64)),
        "position_x": pa.array(scene.xy[agent, step, 0]),
        "position_y": pa.array(scene.xy[agent, step, 1]),
        "heading": pa.array(heading[agent, step]),
        "velocity_x": pa.array(vel[agent, step, 0]),
        "velocity_y": pa.array(vel[agent, step, 1]),
        "scenario_id": same(scene.scene_id, pa.string()),
        "start_timestamp": same(t[0] * NS_PER_S, pa.float64()),
        "end_timestamp": same(t[-1] * NS_PER_S, pa.float64()),
        "num_timestamps": same(len(t), pa.int64()),
        "focal_track_id": same(track_ids[scene.focal], pa.string()),
        "city": same(CITY, pa.string()),
    }
    return pa.table(columns, schema=SCHEMA)


def write_scenario(scene: Scene, folder: Path, observed_only: bool = False) -> Path:
    """`folder/<id>/scenario_<id>.parquet` and `log_map_archive_<id>.json` of one scene, each
    written atomically; the scenario file's path."""
    sid = scene.scene_id
    here = Path(folder) / sid
    table = scenario_table(scene, observed_only)
    path = atomic_write(
        here / f"scenario_{sid}.parquet",
        lambda f: pq.write_table(table, f, version=PARQUET_VERSION),
    )
    world = build_world(int(scene.map_ref.split("seed=", 1)[1]))
    atomic_write_text(
        here / f"log_map_archive_{sid}.json", map_archive_json(world, archive_box(scene))
    )
    return path


def _write(scenes: list[Scene], folder: Path, observed_only: bool) -> list[Path]:
    return [write_scenario(s, folder, observed_only) for s in scenes]


def write_av2_scenarios(
    scenes: list[Scene],
    folder: Path,
    observed_only: bool = False,
    workers: int | None = None,
    progress: bool = False,
) -> list[Path]:
    """Every scene as an Argoverse 2 scenario folder in `folder` (`write_scenario`), across
    `workers` processes (None: every core) when there are many; the scenario files, in order."""
    for seed in {int(s.map_ref.split("seed=", 1)[1]) for s in scenes}:
        drivable_area(seed)  # built once, before any fork, so that workers inherit it
    write = functools.partial(_write, observed_only=observed_only)
    return write_in_parts(write, scenes, folder, workers, progress)


def export_av2(spec: str, split: str, options, out: Path) -> str:
    """A synthetic source's scenes as Argoverse 2 scenarios in `out/<split>/` (train, val and
    test for "all"), the test split's with their observed steps only; a one-line summary.
    `exports.export_scenes` checks the arguments first."""
    from mpbench.data.sources import load_source

    counts = []
    for sp in SPLITS if split == ALL else (split,):
        scenes = load_source(spec, sp, options).scenes
        paths = write_av2_scenarios(
            scenes, Path(out) / sp, sp == "test", options.workers, options.progress
        )
        counts.append(f"{sp} {len(paths):,}")
    return (
        f"wrote Argoverse 2 scenarios with their map archives to {out} ({', '.join(counts)}; "
        f"test: observed steps only): read them with av2:{Path(out) / 'SPLIT'} and --map auto"
    )
