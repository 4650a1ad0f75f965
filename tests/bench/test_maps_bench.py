"""pytest-benchmark: loading a real Argoverse 2 map archive (the largest scenario map of the
shared data), parsed and rasterised as `--map auto` does for each scenario. The target is
under 1 s per archive (`extra_info["target_s"]`); nothing asserts on time."""

from __future__ import annotations

from pathlib import Path

import pytest

from mpbench.maps.av2 import load_av2_map

AV2 = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "argoverse2"
MAPS = sorted((AV2 / "scenarios").glob("*/log_map_archive_*.json"))

pytestmark = [
    pytest.mark.shared,
    pytest.mark.skipif(not MAPS, reason=f"no Argoverse 2 scenario maps under {AV2}"),
]


def test_load_av2_map(benchmark):
    largest = max(MAPS, key=lambda p: p.stat().st_size)
    benchmark.extra_info.update(target_s=1.0, archive_bytes=largest.stat().st_size)
    m = benchmark(load_av2_map, largest)
    assert m.centerlines
