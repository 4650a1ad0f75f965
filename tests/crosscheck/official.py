"""The official av2 package (av2-api 0.3.6) as the reference: its modules, imported or the test
skipped with the reason, and the comparisons the cross-check tests share.

CI (`.ci/run`) checks that av2's modules import before it runs the tests, so there "the
cross-check passed" cannot mean "it was skipped"; MPBENCH_REQUIRE_AV2=1 makes a missing or
broken av2 fail the tests instead of skipping them anywhere.
"""

from __future__ import annotations

import importlib
import os
import warnings
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from mpbench.core.scene import Scene

AV2_VERSION = "0.3.6"
MISSING = (
    f"the official av2 package is not installed (pip install --no-deps av2=={AV2_VERSION}, "
    "as in the README's set-up)"
)
REQUIRE_ENV = "MPBENCH_REQUIRE_AV2"
#: Timestamps: mpbench keeps seconds (float64, ~60 ns apart at 3e8 s), av2-api nanoseconds
#: (float64, ~64 ns apart at 3e17 ns); each rounds once, so they may differ by about that.
TIMESTAMP_ATOL_S = 1e-6

SERIALIZATION = "av2.datasets.motion_forecasting.scenario_serialization"
METRICS = "av2.datasets.motion_forecasting.eval.metrics"
SUBMISSION = "av2.datasets.motion_forecasting.eval.submission"
MAP_API = "av2.map.map_api"


def official(module: str) -> ModuleType:
    """One av2 module: imported, or the test skipped naming the install (failed under CI)."""
    if os.environ.get(REQUIRE_ENV) == "1":
        return importlib.import_module(module)
    return pytest.importorskip(module, reason=MISSING)


def load_scenario(path: Path):
    """av2-api's `ArgoverseScenario` of a scenario parquet file."""
    return official(SERIALIZATION).load_argoverse_scenario_parquet(Path(path))


def assert_same_scenario(scene: Scene, scenario) -> None:
    """mpbench's Scene holds exactly what av2-api reads from the same file: the scenario id, city,
    focal track, the timestamps of the steps held, and every track's object type, category, steps
    and positions (bit for bit); its observed steps are the file's `observed` states. (mpbench
    keeps no heading or velocity.)"""
    assert scene.scene_id == scenario.scenario_id
    assert scene.city == scenario.city_name
    assert scene.track_ids[scene.focal] == scenario.focal_track_id
    assert sorted(scene.track_ids) == sorted(t.track_id for t in scenario.tracks)
    assert len(set(scene.track_ids)) == scene.n_agents
    steps_held = 1 + max(o.timestep for t in scenario.tracks for o in t.object_states)
    assert scene.xy.shape[1] == steps_held
    want_s = np.asarray(scenario.timestamps_ns, np.float64)[:steps_held] / 1e9
    np.testing.assert_allclose(scene.timestamps, want_s, rtol=0, atol=TIMESTAMP_ATOL_S)
    index = {tid: i for i, tid in enumerate(scene.track_ids)}
    for track in scenario.tracks:
        i = index[track.track_id]
        steps = np.array([o.timestep for o in track.object_states])
        xy = np.array([o.position for o in track.object_states], np.float64)
        observed = np.array([o.observed for o in track.object_states])
        assert scene.object_types[i] == track.object_type.value, track.track_id
        assert int(scene.categories[i]) == track.category.value, track.track_id
        np.testing.assert_array_equal(np.flatnonzero(scene.valid[i]), np.sort(steps))
        np.testing.assert_array_equal(scene.xy[i, steps], xy)
        np.testing.assert_array_equal(observed, steps < scene.t_obs)
    has_av = any(t.track_id == "AV" for t in scenario.tracks)
    assert (scene.av >= 0) == has_av and (scene.av < 0 or scene.track_ids[scene.av] == "AV")


def focal_future(scenario, t_obs: int) -> np.ndarray:
    """(T_fut, 2) the focal track's positions after the first t_obs steps, by av2-api."""
    (focal,) = [t for t in scenario.tracks if t.track_id == scenario.focal_track_id]
    states = sorted(focal.object_states, key=lambda o: o.timestep)
    return np.array([o.position for o in states if o.timestep >= t_obs], np.float64)


def official_terms(
    trajectories, probabilities, truth, k: int, *, miss_m: float, normalize: bool
) -> dict:
    """Per-scenario terms (S,) by av2-api's `compute_ade`, `compute_fde`,
    `compute_is_missed_prediction` and `compute_brier_fde`, with the single-agent leaderboard's
    aggregation: the K most probable modes (the order `ChallengeSubmission.from_parquet` gives),
    the one of least FDE among them scored. `normalize` is `compute_brier_fde`'s: the K kept
    modes' probabilities renormalised to sum to 1 (False, its default: as given). Keys: ade,
    fde, miss, brier_fde."""
    m = official(METRICS)
    out: dict[str, list] = {"ade": [], "fde": [], "miss": [], "brier_fde": []}
    for t, p, gt in zip(trajectories, probabilities, truth, strict=True):
        order = np.argsort(-np.asarray(p), kind="stable")[:k]
        tk, pk = np.asarray(t, np.float64)[order], np.asarray(p, np.float64)[order]
        fde = m.compute_fde(tk, gt)
        best = int(np.argmin(fde))
        out["ade"].append(m.compute_ade(tk, gt)[best])
        out["fde"].append(fde[best])
        out["miss"].append(float(m.compute_is_missed_prediction(tk, gt, miss_m)[best]))
        out["brier_fde"].append(m.compute_brier_fde(tk, gt, pk, normalize=normalize)[best])
    return {name: np.asarray(v, np.float64) for name, v in out.items()}


def read_submission(path: Path) -> dict[str, tuple[np.ndarray, dict[str, np.ndarray]]]:
    """av2-api's reading of a challenge parquet: scenario id -> (probabilities (K,), track id ->
    trajectories (K, 60, 2)), the modes most probable first."""
    challenge = official(SUBMISSION).ChallengeSubmission
    with warnings.catch_warnings():  # its sort_values(inplace=True), deprecated by pandas 3
        warnings.filterwarnings("ignore", "The inplace keyword", category=Warning)
        return challenge.from_parquet(Path(path)).predictions
