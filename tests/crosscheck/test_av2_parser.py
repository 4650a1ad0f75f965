"""mpbench's Argoverse 2 parser (`mpbench.data.av2`) against av2-api's
`load_argoverse_scenario_parquet`: every track and state of the real scenarios in ../shared, and
of scenarios written in code, read alike."""

from __future__ import annotations

import importlib.metadata

import pytest

from mpbench.data.av2 import parse_av2_parquet
from mpbench.data.bulk import LoadOptions
from mpbench.data.sources import load_source
from tests.av2_scenarios import write_scenarios
from tests.crosscheck.official import (
    AV2_VERSION,
    SERIALIZATION,
    assert_same_scenario,
    load_scenario,
    official,
)
from tests.data.test_av2 import AV2_DIR, REAL


def _real(prefix: str):
    hits = sorted(AV2_DIR.glob(f"{prefix}*/scenario_*.parquet")) if AV2_DIR.is_dir() else []
    if not hits:
        pytest.skip(f"Argoverse 2 scenario {prefix}… not found under {AV2_DIR}")
    return hits[0]


def test_the_reference_is_the_pinned_release():
    official(SERIALIZATION)
    assert importlib.metadata.version("av2") == AV2_VERSION


@pytest.mark.shared
@pytest.mark.parametrize("prefix", sorted(REAL))
def test_real_scenario_reads_as_av2_api_reads_it(prefix):
    """The four real scenarios (Austin's av2-api test scenario, a train, a val and a test-split
    one of 50 observed steps): tracks, types, categories, steps, positions, focal track, city,
    timestamps."""
    path = _real(prefix)
    scenario = load_scenario(path)
    scene = parse_av2_parquet(str(path), path.read_bytes())
    assert_same_scenario(scene, scenario)
    assert scene.has_future == REAL[prefix][1]


@pytest.mark.shared
def test_real_scenarios_through_the_cache_read_alike(tmp_path):
    """`av2:FOLDER` parsed into the cache, then read back from it: each scene as av2-api reads its
    file."""
    official(SERIALIZATION)
    if not AV2_DIR.is_dir():
        pytest.skip(f"no Argoverse 2 scenarios under {AV2_DIR}")
    opts = LoadOptions(cache_dir=tmp_path, workers=1, progress=False)
    for expected in ("miss", "hit"):
        res = load_source(f"av2:{AV2_DIR}", options=opts)
        assert res.cache == expected and not res.rejected and len(res.scenes) == len(REAL)
        for scene in res.scenes:
            (path,) = AV2_DIR.glob(f"{scene.scene_id}/scenario_*.parquet")
            assert_same_scenario(scene, load_scenario(path))


def test_scenarios_written_in_code_read_alike(tmp_path):
    """The tests' own av2-api-layout scenarios (a late-appearing pedestrian, test-split ones
    without a future) read alike by both."""
    official(SERIALIZATION)
    for sid in write_scenarios(tmp_path, 2, seed=3, n_test=1):
        (path,) = (tmp_path / sid).glob("scenario_*.parquet")
        assert_same_scenario(parse_av2_parquet(str(path), path.read_bytes()), load_scenario(path))
