"""Random Argoverse 2 scenarios written as av2-api scenario parquet files, and submissions in
av2-api's challenge format, built in code for the scoring and predict tests."""

from __future__ import annotations

import uuid
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from mpbench.core.scene import FOCAL_TRACK, SCORED_TRACK, UNSCORED_TRACK

T_OBS, T_FUT, DT = 50, 60, 0.1
START_NS = 3.159843878600125e17  #: a real scenario's start_timestamp


def _track(rng: np.random.Generator, steps: int, origin: np.ndarray) -> np.ndarray:
    """(steps, 2) city-frame metres: a vehicle turning gently at a random speed."""
    speed = rng.uniform(2.0, 15.0)
    heading = rng.uniform(-np.pi, np.pi) + np.cumsum(rng.normal(0.0, 0.01, steps))
    step = speed * DT * np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    return origin + np.cumsum(step, axis=0)


def scenario_table(scenario_id: str, rng: np.random.Generator, future: bool = True) -> pa.Table:
    """One scenario in av2-api's column layout: a focal track, a scored and an unscored one that
    appears late, and the AV; 110 steps, or the 50 observed ones of a test-split scenario."""
    steps = T_OBS + (T_FUT if future else 0)
    origin = rng.uniform(-3000.0, 3000.0, 2)
    ids = [str(n) for n in rng.choice(100_000, 3, replace=False)]
    tracks = [
        (ids[0], "vehicle", FOCAL_TRACK, 0),
        (ids[1], "vehicle", SCORED_TRACK, 0),
        (ids[2], "pedestrian", UNSCORED_TRACK, 20),
        ("AV", "vehicle", UNSCORED_TRACK, 0),
    ]
    parts = []
    for track_id, kind, category, first in tracks:
        xy = _track(rng, steps, origin + rng.uniform(-30, 30, 2))[first:]
        n = len(xy)
        vel = np.gradient(xy, DT, axis=0)
        parts.append(
            pd.DataFrame(
                {
                    "observed": np.arange(first, steps) < T_OBS,
                    "track_id": track_id,
                    "object_type": kind,
                    "object_category": category,
                    "timestep": np.arange(first, steps),
                    "position_x": xy[:, 0],
                    "position_y": xy[:, 1],
                    "heading": np.arctan2(vel[:, 1], vel[:, 0]),
                    "velocity_x": vel[:, 0],
                    "velocity_y": vel[:, 1],
                    "scenario_id": [scenario_id] * n,
                }
            )
        )
    df = pd.concat(parts, ignore_index=True)
    df["start_timestamp"] = START_NS
    df["end_timestamp"] = START_NS + (T_OBS + T_FUT - 1) * DT * 1e9
    df["num_timestamps"] = T_OBS + T_FUT
    df["focal_track_id"] = ids[0]
    df["city"] = "austin"
    return pa.Table.from_pandas(df, preserve_index=False)


def write_scenarios(folder: Path, n: int, seed: int = 0, n_test: int = 0) -> list[str]:
    """n scenarios with futures and n_test without, one folder each as Argoverse 2 ships them
    (`<id>/scenario_<id>.parquet`, no map); their ids."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n + n_test):
        sid = str(uuid.UUID(int=int(rng.integers(0, 2**63)) << 64 | i))
        (folder / sid).mkdir(parents=True, exist_ok=True)
        pq.write_table(
            scenario_table(sid, rng, future=i < n), folder / sid / f"scenario_{sid}.parquet"
        )
        out.append(sid)
    return out


def av2_submission(path: Path, rows: list[tuple[str, str, float, np.ndarray]]) -> Path:
    """A challenge parquet written as av2-api's `ChallengeSubmission.to_parquet` does (a pandas
    frame of SUBMISSION_COL_NAMES, one row per scenario, track and mode): rows of (scenario_id,
    track_id, probability, trajectory (H, 2))."""
    df = pd.DataFrame(
        [(s, t, p, xy[:, 0], xy[:, 1]) for s, t, p, xy in rows],
        columns=[
            "scenario_id",
            "track_id",
            "probability",
            "predicted_trajectory_x",
            "predicted_trajectory_y",
        ],
    )
    df.to_parquet(path)
    return path
