"""Argoverse 2 map archives: files written in code in the real format, bad files, and the real
scenario and sensor-log maps in ../shared."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mpbench.core.errors import DataError
from mpbench.data.av2 import parse_av2_parquet
from mpbench.maps.av2 import (
    MARGIN_M,
    NUM_CENTERLINE_POINTS,
    RESOLUTION_M,
    UNKNOWN_CITY,
    list_av2_maps,
    load_av2_map,
    midpoint_line,
)

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"
AV2 = SHARED / "argoverse2"
MIAMI_LOG = "3b3570b4-7b0b-3268-a571-b0889dbf40b6"


def pts(*xy: tuple[float, float], z: float = 12.5) -> list[dict]:
    return [{"x": x, "y": y, "z": z} for x, y in xy]


def square(x0: float, y0: float, x1: float, y1: float) -> list[dict]:
    """A closed ring (first vertex repeated last, as the real files have)."""
    return pts((x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0))


def lane(i: int, left, right, centerline=None) -> dict:
    seg = {
        "id": i,
        "is_intersection": False,
        "lane_type": "VEHICLE",
        "left_lane_boundary": left,
        "left_lane_mark_type": "SOLID_WHITE",
        "right_lane_boundary": right,
        "right_lane_mark_type": "DASHED_WHITE",
        "successors": [],
        "predecessors": [],
        "right_neighbor_id": None,
        "left_neighbor_id": None,
    }
    if centerline is not None:
        seg["centerline"] = centerline
    return seg


def archive() -> dict:
    """Two drivable areas (an L of two rectangles about (1000, 2000)), a lane with a centre line
    of its own (a scenario map's) and one without (a sensor-log map's)."""
    return {
        "drivable_areas": {
            "11": {"area_boundary": square(1000, 2000, 1040, 2010), "id": 11},
            "12": {"area_boundary": square(1030, 2010, 1040, 2050), "id": 12},
        },
        "lane_segments": {
            "21": lane(
                21,
                pts((1000, 2007), (1040, 2007)),
                pts((1000, 2003), (1040, 2003)),
                centerline=pts((1000, 2005), (1020, 2005.5), (1040, 2005), z=0.0),
            ),
            "22": lane(22, pts((1033, 2010), (1033, 2050)), pts((1037, 2010), (1037, 2050))),
        },
        "pedestrian_crossings": {
            "31": {
                "edge1": pts((1030, 2012), (1040, 2012)),
                "edge2": pts((1030, 2014), (1040, 2014)),
            }
        },
    }


def write(path: Path, content) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(content if isinstance(content, bytes) else json.dumps(content).encode())
    return path


@pytest.fixture
def scenario_map(tmp_path) -> Path:
    return write(tmp_path / "s" / "log_map_archive_0a0a2bb7-0000.json", archive())


def test_drivable_raster(scenario_map):
    m = load_av2_map(scenario_map)
    assert m.resolution == pytest.approx(RESOLUTION_M) == pytest.approx(0.5)
    inside = np.array([[1000.3, 2000.3], [1039.7, 2009.7], [1035.0, 2049.7], [1020, 2005]])
    outside = np.array([[999.7, 2005], [1020, 2010.3], [1029.7, 2030], [1040.3, 2030], [0, 0]])
    assert m.contains(inside).all() and not m.contains(outside).any()
    assert m.raster.sum() * 0.25 == pytest.approx(40 * 10 + 10 * 40, rel=0.02)
    xmin, ymin, xmax, ymax = m.bounds()
    assert xmin == pytest.approx(1000 - MARGIN_M) and ymin == pytest.approx(2000 - MARGIN_M)
    assert xmax >= 1040 + MARGIN_M and ymax >= 2050 + MARGIN_M
    assert m.source == f"av2:{scenario_map}"


@pytest.mark.parametrize("res", [0.1, 1.0])
def test_resolution(scenario_map, res):
    m = load_av2_map(scenario_map, resolution=res)
    assert m.resolution == pytest.approx(res)
    assert m.raster.sum() * res**2 == pytest.approx(800, rel=0.02)
    with pytest.raises(ValueError, match="resolution"):
        load_av2_map(scenario_map, resolution=-res)


def test_centerlines(scenario_map):
    own, computed = load_av2_map(scenario_map).centerlines
    np.testing.assert_array_equal(own, [[1000, 2005], [1020, 2005.5], [1040, 2005]])
    assert computed.shape == (NUM_CENTERLINE_POINTS, 2) and computed.dtype == np.float64
    np.testing.assert_allclose(computed[:, 0], 1035.0)
    np.testing.assert_allclose(computed[:, 1], np.linspace(2010, 2050, NUM_CENTERLINE_POINTS))


def test_midpoint_line_resamples_by_arc_length():
    """As av2-api: both boundaries at n points equally spaced along their own length."""
    left = np.array([[0.0, 2.0], [9.0, 2.0]])  # straight, 9 m
    right = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 0.0], [9.0, 0.0]])  # a repeated vertex
    np.testing.assert_allclose(
        midpoint_line(left, right, 4), [[0, 1], [3, 1], [6, 1], [9, 1]], atol=1e-12
    )
    bent = np.array([[0.0, 0.0], [6.0, 0.0], [6.0, 3.0]])  # 9 m, a corner at 6 m
    straight = np.array([[0.0, 0.0], [9.0, 0.0]])
    expected = np.array([[0, 0], [3, 0], [6, 0], [6, 3]]) + np.array(
        [[0, 0], [3, 0], [6, 0], [9, 0]]
    )
    np.testing.assert_allclose(midpoint_line(bent, straight, 4), expected / 2, atol=1e-12)
    # 3-D boundaries: the arc length counts the climb, the output drops z
    up = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 4.0], [6.0, 0.0, 4.0]])  # 5 m then 3 m
    flat = np.array([[0.0, 0.0, 0.0], [8.0, 0.0, 0.0]])
    line = midpoint_line(up, flat, 3)
    np.testing.assert_allclose(line, [[0, 0], [(2.4 + 4) / 2, 0], [(6 + 8) / 2, 0]], atol=1e-12)


def test_midpoint_line_cul_de_sac():
    """A one-point boundary: av2-api pivots around it, one point per vertex of the other."""
    tip = np.array([[5.0, 5.0]])
    arc = np.array([[0.0, 0.0], [5.0, -1.0], [10.0, 0.0]])
    np.testing.assert_allclose(midpoint_line(tip, arc), (tip + arc) / 2)
    np.testing.assert_allclose(midpoint_line(arc, tip), (tip + arc) / 2)


def test_city(tmp_path):
    a = archive()
    sensor = write(tmp_path / f"log_map_archive_{MIAMI_LOG}____MIA_city_47894.json", a)
    scen = write(tmp_path / "log_map_archive_0a0a2bb7.json", a)
    assert load_av2_map(sensor).city == "MIA"
    assert load_av2_map(sensor, city="pittsburgh").city == "MIA"  # the file name wins
    assert load_av2_map(scen, city="pittsburgh").city == "PIT"
    assert load_av2_map(scen, city="ATX").city == "ATX"
    assert load_av2_map(scen).city == UNKNOWN_CITY == load_av2_map(scen, city="unknown").city


def test_list_av2_maps(tmp_path):
    a = write(tmp_path / "x" / "b" / "log_map_archive_2.json", archive())
    b = write(tmp_path / "x" / "a" / "map" / "log_map_archive_1____PIT_city_1.json", archive())
    write(tmp_path / "x" / "a" / "scenario_1.parquet", b"")
    write(tmp_path / "x" / "a" / "other.json", archive())
    assert list_av2_maps(tmp_path / "x") == sorted([a, b])
    assert list_av2_maps(a) == [a]
    write(tmp_path / "empty" / "deeper" / "map.json", archive())
    with pytest.raises(DataError, match="no log_map_archive") as e:
        list_av2_maps(tmp_path / "empty")
    assert e.value.kind == "no map files"
    with pytest.raises(DataError, match="no such file") as e:
        list_av2_maps(tmp_path / "nope")
    assert e.value.kind == "missing path"


def _set(d: dict, keys: tuple, value) -> dict:
    node = d
    for k in keys[:-1]:
        node = node[k]
    node[keys[-1]] = value
    return d


GOOD = json.dumps(archive()).encode()

BAD = {
    "empty file": (b"", "corrupt map JSON", "not valid JSON"),
    "truncated": (GOOD[: len(GOOD) // 2], "corrupt map JSON", "not valid JSON"),
    "binary": (b"\xff\xfe\x00garbage", "corrupt map JSON", "not valid JSON"),
    "array": (b"[1, 2]", "bad map format", "not an object"),
    "no drivable areas": ({"lane_segments": {}}, "bad map format", "no drivable_areas"),
    "areas a list": (
        {"drivable_areas": [archive()["drivable_areas"]["11"]]},
        "bad map format",
        "drivable_areas is a JSON array",
    ),
    "area not object": ({"drivable_areas": {"1": [1, 2]}}, "bad map format", "area_boundary"),
    "no boundary": ({"drivable_areas": {"1": {"id": 1}}}, "bad map format", "area_boundary"),
    "boundary not list": (
        _set(archive(), ("drivable_areas", "11", "area_boundary"), {"x": 1, "y": 2}),
        "bad map format",
        "drivable area 11 is a JSON object, not a list",
    ),
    "point not object": (
        _set(archive(), ("drivable_areas", "12", "area_boundary"), [[1, 2], [3, 4], [5, 6]]),
        "bad map format",
        "point 0",
    ),
    "point without y": (
        _set(archive(), ("drivable_areas", "12", "area_boundary", 2), {"x": 1.0, "z": 0.0}),
        "bad map format",
        "drivable area 12 point 2",
    ),
    "string coordinate": (
        _set(archive(), ("drivable_areas", "12", "area_boundary", 1, "x"), "1030.5"),
        "bad coordinate",
        "non-numeric",
    ),
    "null coordinate": (
        _set(archive(), ("drivable_areas", "12", "area_boundary", 1, "z"), None),
        "bad coordinate",
        "non-numeric",
    ),
    "bool coordinate": (
        _set(archive(), ("drivable_areas", "12", "area_boundary", 1, "y"), True),
        "bad coordinate",
        "non-numeric",
    ),
    "NaN coordinate": (
        GOOD.replace(b'"x": 1040', b'"x": NaN', 1),
        "bad coordinate",
        "NaN or infinite",
    ),
    "empty map": ({"drivable_areas": {}, "lane_segments": {}}, "empty map", "no drivable area"),
    "degenerate areas": (
        {"drivable_areas": {"1": {"area_boundary": pts((0, 0), (1, 1))}}},
        "empty map",
        "no drivable area",
    ),
    "lanes a list": (
        _set(archive(), ("lane_segments",), []),
        "bad map format",
        "lane_segments is a JSON array",
    ),
    "lane without boundary": (
        _set(archive(), ("lane_segments", "22"), {"id": 22, "right_lane_boundary": []}),
        "bad map format",
        "lane segment 22 has no centerline and no left_lane_boundary",
    ),
    "lane boundary empty": (
        _set(archive(), ("lane_segments", "22", "left_lane_boundary"), []),
        "bad map format",
        "empty lane boundary",
    ),
    "bad centerline": (
        _set(archive(), ("lane_segments", "21", "centerline", 0, "y"), "2005"),
        "bad coordinate",
        "lane segment 21 centerline point 0",
    ),
    "huge extent": (
        _set(archive(), ("drivable_areas", "12", "area_boundary", 2, "x"), 1e9),
        "map too large",
        "pixels",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_files(tmp_path, case):
    content, kind, reason = BAD[case]
    path = write(tmp_path / "log_map_archive_bad.json", content)
    with pytest.raises(DataError) as e:
        load_av2_map(path)
    assert e.value.kind == kind
    assert reason in e.value.reason
    assert "\n" not in str(e.value) and str(path) in str(e.value)


def test_unreadable(tmp_path):
    with pytest.raises(DataError, match="cannot read") as e:
        load_av2_map(tmp_path / "log_map_archive_missing.json")
    assert e.value.kind == "unreadable file"


def test_missing_optional_layers(tmp_path):
    """Only drivable_areas is needed; no lane_segments means no centre lines."""
    path = write(
        tmp_path / "log_map_archive_x.json", {"drivable_areas": archive()["drivable_areas"]}
    )
    m = load_av2_map(path)
    assert m.centerlines == () and m.raster.any()


# --- the real maps in ../shared --------------------------------------------------------------


def _real_scenario_maps() -> list[Path]:
    return sorted((AV2 / "scenarios").glob("*/log_map_archive_*.json"))


def _real_sensor_maps() -> list[Path]:
    return sorted((AV2 / "maps").glob("*/map/log_map_archive_*.json"))


def _need(files: list[Path], what: str) -> None:
    if not files:
        pytest.skip(f"no real Argoverse 2 {what} under {AV2} (the shared data is absent)")


@pytest.mark.shared
@pytest.mark.parametrize("i", range(4))
def test_real_scenario_focal_agent_on_drivable_area(i):
    files = _real_scenario_maps()
    _need(files, "scenario maps")
    if i >= len(files):
        pytest.skip(f"only {len(files)} scenario maps")
    path = files[i]
    parquet = next(path.parent.glob("scenario_*.parquet"))
    scene = parse_av2_parquet(str(parquet), parquet.read_bytes())
    m = load_av2_map(path, city=scene.city)
    xy = scene.xy_obs[scene.focal]
    xy = xy[np.isfinite(xy).all(axis=1)]
    assert len(xy) > 10
    share = m.contains(xy).mean()
    assert share >= 0.9, f"{path.name}: only {share:.0%} of the focal agent's points inside"
    # the scenario maps carry their own centre lines: one per lane segment
    n_lanes = len(json.loads(path.read_bytes())["lane_segments"])
    assert len(m.centerlines) == n_lanes


@pytest.mark.shared
def test_real_maps_load():
    """Every real map archive loads with a plausible drivable share and its centre lines (how
    fast: tests/bench/test_maps_bench.py)."""
    files = _real_scenario_maps() + _real_sensor_maps()
    _need(files, "maps")
    for path in files:
        m = load_av2_map(path)
        assert 0.05 < m.drivable_share() < 0.5 and m.centerlines


@pytest.mark.shared
def test_real_miami_sensor_map():
    files = [p for p in _real_sensor_maps() if p.parent.parent.name == MIAMI_LOG]
    _need(files, f"sensor-log map {MIAMI_LOG}")
    (path,) = files
    m = load_av2_map(path)
    assert m.city == "MIA" and m.source == f"av2:{path}"
    archive_ = json.loads(path.read_bytes())
    assert not any("centerline" in s for s in archive_["lane_segments"].values())
    assert len(m.centerlines) == len(archive_["lane_segments"])
    assert all(len(c) == NUM_CENTERLINE_POINTS for c in m.centerlines)
    # computed centre lines lie on the drivable area
    share = np.mean([m.contains(c).mean() for c in m.centerlines])
    assert share > 0.9


@pytest.mark.shared
def test_real_sensor_map_cities():
    files = _real_sensor_maps()
    _need(files, "sensor-log maps")
    assert sorted(load_av2_map(p).city for p in files) == ["MIA", "PIT", "PIT", "PIT"]
    assert list_av2_maps(AV2 / "maps") == files
