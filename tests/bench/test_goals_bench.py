"""pytest-benchmark: the map-based goal points of real scenes, the Argoverse 1 sample's val split
with the OpenStreetMap drivable area (maps looked up beforehand, as a data loader caches them).
Every test run measures it briefly (pyproject's pytest options); the target is under 1 ms
per scene (`extra_info["ms_per_scene"]`). Nothing asserts on time."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mpbench.models.goals import GoalSettings, goal_points_batch

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"
SAMPLE = SHARED / "argoverse1" / "av1-sample.tar.xz"
NAVMAP = SHARED / "osm" / "argoverse-navmap"

pytestmark = [
    pytest.mark.shared,
    pytest.mark.skipif(
        not (SAMPLE.exists() and NAVMAP.exists()), reason=f"no {SAMPLE} or {NAVMAP}"
    ),
]


@pytest.fixture(scope="module")
def scenes_and_maps():
    """The val split (10 % of 3,514 scenes) and its maps, through the default cache as the CLI
    reads them."""
    from mpbench.data.sources import load_source
    from mpbench.maps.provider import open_maps

    scenes = load_source(f"av1:{SAMPLE}", "val").scenes
    provider = open_maps(f"osm:{NAVMAP}")
    return scenes, [provider.lookup(s).map for s in scenes]


def test_goal_points_av1_osm(benchmark, scenes_and_maps):
    scenes, maps = scenes_and_maps
    settings = GoalSettings()
    out = benchmark(goal_points_batch, scenes, maps, settings)
    assert out.shape == (len(scenes), settings.n_goals, 2)
    assert np.isfinite(out).all()
    if benchmark.stats is not None:  # measured (not --benchmark-disable)
        benchmark.extra_info["scenes"] = len(scenes)
        benchmark.extra_info["ms_per_scene"] = 1e3 * benchmark.stats["mean"] / len(scenes)
