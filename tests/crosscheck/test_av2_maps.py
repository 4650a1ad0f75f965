"""mpbench's Argoverse 2 map reader (`mpbench.maps.av2`) against av2-api's
`ArgoverseStaticMap` on the real archives in ../shared: the centre lines it builds where a file
has none (the sensor-log maps) are av2-api's, and its drivable raster, which DAC looks points up
in, agrees with av2-api's `DrivableAreaMapLayer`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mpbench.maps.av2 import load_av2_map
from tests.crosscheck.official import MAP_API, official
from tests.maps.test_av2_maps import AV2

#: mpbench rasterises at 0.5 m (`mpbench.maps.av2.RESOLUTION_M`), av2-api at 0.1 m with its
#: vertices rounded to the pixel: they differ within about a pixel of an edge only. Measured on
#: the eight maps: 99.3 to 99.8 % of points inside the drivable areas' bounds agree.
MIN_RASTER_AGREEMENT = 0.99
N_POINTS = 20_000
COARSE_M = 5.0  #: a raster resolution for reading centre lines only: they do not depend on it


def _archives(pattern: str) -> list[Path]:
    found = sorted(AV2.glob(pattern)) if AV2.is_dir() else []
    if not found:
        pytest.skip(f"no Argoverse 2 map archives {pattern} under {AV2}")
    return found


@pytest.mark.shared
def test_centre_lines_are_av2_apis():
    """A sensor-log map's lanes have no centre line: mpbench's, from the two boundaries, is
    av2-api's `get_lane_segment_centerline` (x, y), lane for lane, in the file's order."""
    map_api = official(MAP_API)
    for path in _archives("maps/*/map/log_map_archive_*.json"):
        static = map_api.ArgoverseStaticMap.from_json(path)
        ours = load_av2_map(path, resolution=COARSE_M).centerlines
        assert len(ours) == len(static.vector_lane_segments) > 100
        for line, lane_id in zip(ours, static.vector_lane_segments, strict=True):
            want = static.get_lane_segment_centerline(lane_id)[:, :2]
            np.testing.assert_allclose(line, want, rtol=0, atol=1e-9, err_msg=f"{path}: {lane_id}")


@pytest.mark.shared
def test_drivable_raster_agrees_with_av2_api():
    """Random points within each map's drivable areas' bounds: mpbench's `contains` against
    av2-api's rasterised drivable areas (off its raster: not drivable, as in mpbench)."""
    map_api = official(MAP_API)
    rng = np.random.default_rng(0)
    for path in _archives("scenarios/*/log_map_archive_*.json") + _archives(
        "maps/*/map/log_map_archive_*.json"
    ):
        areas = map_api.ArgoverseStaticMap.from_json(path).get_scenario_vector_drivable_areas()
        layer = map_api.DrivableAreaMapLayer.from_vector_data(areas)
        xy = np.concatenate([a.xyz[:, :2] for a in areas])
        pts = rng.uniform(xy.min(axis=0), xy.max(axis=0), (N_POINTS, 2))
        theirs = layer.get_raster_values_at_coords(pts, fill_value=0).astype(bool)
        ours = load_av2_map(path).contains(pts)
        assert 0.05 < theirs.mean() < 0.5, path  # both drivable and not are sampled
        assert (ours == theirs).mean() > MIN_RASTER_AGREEMENT, path
