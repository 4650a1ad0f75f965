"""Argoverse 1 map rasters: files written in code in the official format, checked against
argoverse-api's query rule; bad files; the vector-map XML's centre lines."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mpbench.core.errors import DataError
from mpbench.maps.av1 import (
    CITY_IDS,
    load_av1_maps,
    raster_name,
    read_vector_map,
    transform_name,
    vector_map_name,
    write_av1_map,
)

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"
PIT, MIA = CITY_IDS["PIT"], CITY_IDS["MIA"]


def se2(theta: float, tx: float, ty: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, tx], [s, c, ty], [0.0, 0.0, 1.0]])


def pattern(h: int = 70, w: int = 90, seed: int = 0) -> np.ndarray:
    """(h, w) uint8 0/1: 4-pixel checker blocks, a few pixels flipped at random, the borders set
    (so the official rule's skipped row 0 / column 0 matters)."""
    vv, uu = np.mgrid[0:h, 0:w]
    r = ((uu // 4 + vv // 4) % 2).astype(np.uint8)
    flip = np.random.default_rng(seed).random((h, w)) < 0.1
    r[flip] ^= 1
    r[0, :] = r[:, 0] = r[-1, :] = r[:, -1] = 1
    return r


def official_rule(raster: np.ndarray, m: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """argoverse-api's `get_raster_layer_points_boolean`, written out: round the city points,
    apply the file's matrix, cast to int, index [y, x] inside (0, W) x (0, H)."""
    city = np.round(xy[:, :2]).astype(np.int64)
    hom = np.hstack([city, np.ones((len(city), 1))])
    ij = hom.dot(m.T)[:, :2].astype(np.int64)
    h, w = raster.shape
    ok = (ij[:, 1] > 0) & (ij[:, 1] < h) & (ij[:, 0] > 0) & (ij[:, 0] < w)
    values = np.zeros(len(xy))
    values[ok] = raster[ij[ok, 1], ij[ok, 0]]
    return values == 1.0


def random_city_points(raster: np.ndarray, m: np.ndarray, n: int, seed: int) -> np.ndarray:
    """Points over the raster's footprint in the city frame and 5 m around it."""
    h, w = raster.shape
    uv = np.random.default_rng(seed).uniform([-5, -5], [w + 5, h + 5], (n, 2))
    inv = np.linalg.inv(m)
    return uv @ inv[:2, :2].T + inv[:2, 2]


@pytest.mark.parametrize(
    "m",
    [
        se2(0.0, 0.0, 0.0),
        se2(0.0, -2320.0, 415.0),  # axis-aligned, integer shift: the real files' kind
        se2(0.0, 17.3, -4.6),
        se2(np.pi, 95.5, 80.25),
        se2(np.pi / 2, 12.0, -7.0),
        se2(0.61, -812.37, 1404.9),
        se2(-2.3, 3.3, 55.0),
    ],
    ids=["identity", "shift", "fraction", "half-turn", "quarter-turn", "rotated", "rotated-2"],
)
def test_contains_agrees_with_official_rule(tmp_path, m):
    raster = pattern()
    write_av1_map(tmp_path, "PIT", PIT, raster, m)
    dm = load_av1_maps(tmp_path)["PIT"]
    xy = random_city_points(raster, m, 40_000, seed=1)
    expected = official_rule(raster, m, xy)
    assert 0.2 < expected.mean() < 0.8  # the pattern is exercised on and off
    np.testing.assert_array_equal(dm.contains(xy), expected)
    # integer city points (ties of the rounding never occur there) and far-off points
    ij = np.round(xy[:2000])
    np.testing.assert_array_equal(dm.contains(ij), official_rule(raster, m, ij))
    far = np.array([[1e6, 0.0], [-1e6, 3.0], [np.nan, 0.0]])
    assert not dm.contains(far).any()


def test_map_fields(tmp_path):
    m = se2(0.0, -100.0, 50.0)
    write_av1_map(tmp_path, "MIA", MIA, pattern(), m)
    maps = load_av1_maps(tmp_path)
    assert list(maps) == ["MIA"]
    dm = maps["MIA"]
    assert dm.city == "MIA" and dm.source == f"av1:{tmp_path}"
    assert dm.resolution == pytest.approx(1.0) and dm.centerlines == ()
    xmin, ymin, xmax, ymax = dm.bounds()  # image (u, v) = city + (-100, 50)
    assert xmin <= 101 and xmax >= 100 + 90 and ymin <= -49 and ymax >= -50 + 70


def test_file_format(tmp_path):
    raster = pattern().astype(bool)
    m = se2(0.3, 1.0, 2.0)
    write_av1_map(tmp_path, "PIT", PIT, raster, m)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == [
        "PIT_10314_driveable_area_mat_2019_05_28.npy",
        "PIT_10314_npyimage_to_city_se2_2019_05_28.npy",
    ]
    r = np.load(tmp_path / raster_name("PIT", PIT), allow_pickle=False)
    t = np.load(tmp_path / transform_name("PIT", PIT), allow_pickle=False)
    assert r.dtype == np.uint8 and r.shape == raster.shape and set(np.unique(r)) == {0, 1}
    np.testing.assert_array_equal(r, raster)
    assert t.dtype == np.float64 and t.shape == (3, 3)
    np.testing.assert_array_equal(t, m)


def test_official_layout_and_two_cities(tmp_path):
    """argoverse-api keeps its files in map_files/; ground-height and other files are ignored."""
    files = tmp_path / "map_files"
    write_av1_map(files, "PIT", PIT, pattern(seed=1), se2(0.0, 10.0, 20.0))
    write_av1_map(files, "MIA", MIA, pattern(seed=2), se2(0.0, -5.0, 3.0))
    np.save(files / "PIT_10314_ground_height_mat_2019_05_28.npy", np.zeros((3, 3), np.float16))
    np.save(files / "PIT_10314_halluc_bbox_table.npy", np.zeros((4, 4)))
    (files / "PIT_10314_tableidx_to_laneid_map.json").write_text("{}")
    maps = load_av1_maps(tmp_path)
    assert sorted(maps) == ["MIA", "PIT"]
    assert maps["PIT"].raster.sum() != maps["MIA"].raster.sum()


def test_hand_saved_bool_raster_and_float32_transform(tmp_path):
    raster = pattern() == 1
    m = se2(0.0, 4.0, 4.0)
    np.save(tmp_path / raster_name("PIT", PIT), raster)
    np.save(tmp_path / transform_name("PIT", PIT), m.astype(np.float32))
    dm = load_av1_maps(tmp_path)["PIT"]
    xy = random_city_points(raster, m, 5000, seed=3)
    np.testing.assert_array_equal(dm.contains(xy), official_rule(raster.astype(np.uint8), m, xy))


# An Argoverse 1 vector map as argoverse-api's loader documents and reads it.
VECTOR_MAP = """<?xml version="1.0" encoding="UTF-8"?>
<ArgoverseVectorMap>
  <node id="0" x="3168.066310258233" y="1674.663991981186" />
  <node id="1" x="3170.5" y="1680.25" />
  <node id="2" x="3173.0" y="1686.0" />
  <node id="3" x="3100.0" y="1600.0" height="-14.5" />
  <node id="4" x="3104.0" y="1603.0" height="-14.7" />
  <node id="5" x="3000.0" y="1500.0" />
  <way lane_id="9604854">
    <tag k="has_traffic_control" v="False" />
    <tag k="turn_direction" v="NONE" />
    <tag k="is_intersection" v="False" />
    <tag k="l_neighbor_id" v="None" />
    <tag k="r_neighbor_id" v="9604855" />
    <nd ref="0" />
    <nd ref="1" />
    <nd ref="2" />
    <tag k="predecessor" v="9608794" />
    <tag k="successor" v="9609147" />
  </way>
  <way lane_id="9604855">
    <tag k="has_traffic_control" v="True" />
    <tag k="turn_direction" v="LEFT" />
    <tag k="is_intersection" v="True" />
    <tag k="l_neighbor_id" v="9604854" />
    <tag k="r_neighbor_id" v="None" />
    <nd ref="3" />
    <nd ref="4" />
  </way>
  <way lane_id="9604856">
    <tag k="has_traffic_control" v="False" />
    <tag k="turn_direction" v="NONE" />
    <tag k="is_intersection" v="False" />
    <tag k="l_neighbor_id" v="None" />
    <tag k="r_neighbor_id" v="None" />
    <nd ref="5" />
  </way>
</ArgoverseVectorMap>
"""


def test_vector_map_centerlines(tmp_path):
    files = tmp_path / "map_files"
    write_av1_map(files, "MIA", MIA, pattern(), se2(0.0, -3000.0, -1500.0))
    (files / vector_map_name("MIA", MIA)).write_text(VECTOR_MAP)
    (files / vector_map_name("PIT", PIT)).write_text("not XML")  # no PIT raster: not read
    lines = load_av1_maps(tmp_path)["MIA"].centerlines
    assert len(lines) == 2  # the one-node lane is no line
    np.testing.assert_array_equal(
        lines[0], [[3168.066310258233, 1674.663991981186], [3170.5, 1680.25], [3173.0, 1686.0]]
    )
    np.testing.assert_array_equal(lines[1], [[3100.0, 1600.0], [3104.0, 1603.0]])
    assert all(ln.dtype == np.float64 and ln.shape[1] == 2 for ln in lines)


def test_vector_map_round_trip(tmp_path):
    lines = [np.array([[0.0, 1.5], [2.25, 3.0]]), np.array([[1e3, -2e3], [1e3 + 1 / 3, 5.0]])]
    write_av1_map(tmp_path, "PIT", PIT, pattern(), se2(0, 0, 0), centerlines=lines)
    got = load_av1_maps(tmp_path)["PIT"].centerlines
    assert len(got) == 2
    for a, b in zip(got, lines, strict=True):
        np.testing.assert_array_equal(a, b)


def _one_line(e: DataError, name: str) -> None:
    assert "\n" not in str(e) and name in str(e)


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("<ArgoverseVectorMap><node id='0' x='1'", "not readable XML"),
        ("<ArgoverseVectorMap><node id='0' x='a' y='1'/></ArgoverseVectorMap>", "numeric"),
        (
            "<ArgoverseVectorMap><node id='0' x='1' y='1'/>"
            "<way lane_id='7'><nd ref='0'/><nd ref='9'/></way></ArgoverseVectorMap>",
            "lane 7",
        ),
    ],
    ids=["truncated", "non-numeric", "dangling-ref"],
)
def test_bad_vector_map(tmp_path, text, reason):
    write_av1_map(tmp_path, "PIT", PIT, pattern(), se2(0, 0, 0))
    (tmp_path / vector_map_name("PIT", PIT)).write_text(text)
    with pytest.raises(DataError, match=reason) as e:
        load_av1_maps(tmp_path)
    _one_line(e.value, vector_map_name("PIT", PIT))
    with pytest.raises(DataError):
        read_vector_map(tmp_path / vector_map_name("PIT", PIT))


def test_missing_folder(tmp_path):
    with pytest.raises(DataError, match="no such folder") as e:
        load_av1_maps(tmp_path / "nope")
    assert e.value.kind == "missing folder"


def test_no_map_files(tmp_path):
    (tmp_path / "map_files").mkdir()
    (tmp_path / "PIT_10314_ground_height_mat_2019_05_28.npy").write_bytes(b"")
    with pytest.raises(DataError, match=r"no .*driveable_area_mat") as e:
        load_av1_maps(tmp_path)
    assert e.value.kind == "no map files"


@pytest.mark.parametrize("drop", ["raster", "transform"])
def test_half_a_map(tmp_path, drop):
    write_av1_map(tmp_path, "PIT", PIT, pattern(), se2(0, 0, 0))
    gone = raster_name("PIT", PIT) if drop == "raster" else transform_name("PIT", PIT)
    (tmp_path / gone).unlink()
    with pytest.raises(DataError, match=f"{gone} is missing") as e:
        load_av1_maps(tmp_path)
    assert e.value.kind == f"missing {drop}"
    _one_line(e.value, "PIT_10314")


def test_duplicate_city(tmp_path):
    write_av1_map(tmp_path, "PIT", PIT, pattern(), se2(0, 0, 0))
    write_av1_map(tmp_path / "map_files", "PIT", PIT, pattern(), se2(0, 0, 0))
    with pytest.raises(DataError, match="two maps") as e:
        load_av1_maps(tmp_path)
    assert e.value.kind == "duplicate map"


def _npy_bytes(a: np.ndarray, tmp_path: Path) -> bytes:
    f = tmp_path / "scratch.npy"
    np.save(f, a)
    data = f.read_bytes()
    f.unlink()
    return data


GOOD_RASTER = pattern(20, 30)
GOOD_SE2 = se2(0.2, 1.0, 1.0)


@pytest.mark.parametrize(
    ("which", "content", "kind", "reason"),
    [
        ("raster", b"", "corrupt npy", "not a loadable"),
        ("raster", b"\x93NUMPY garbage", "corrupt npy", "not a loadable"),
        ("raster", "truncated", "corrupt npy", "not a loadable"),
        ("raster", np.array([{"a": 1}], dtype=object), "corrupt npy", "not a loadable"),
        ("raster", np.zeros(5, np.uint8), "bad raster", "2-D"),
        ("raster", np.zeros((2, 3, 4), np.uint8), "bad raster", "2-D"),
        ("raster", np.zeros((0, 4), np.uint8), "bad raster", "2-D"),
        ("raster", np.full((3, 3), "1"), "bad raster", "dtype"),
        ("transform", b"PK\x03\x04", "corrupt npy", "not a loadable"),
        ("transform", "truncated", "corrupt npy", "not a loadable"),
        ("transform", np.eye(2), "bad transform", "3x3"),
        ("transform", np.eye(3).ravel(), "bad transform", "3x3"),
        ("transform", np.diag([2.0, 2.0, 1.0]), "bad transform", "not a rotation"),
        ("transform", np.diag([1.0, -1.0, 1.0]), "bad transform", "not a rotation"),
        ("transform", np.array([[1, 0, 5], [0, 1, 5], [0.1, 0, 1]]), "bad transform", "last row"),
        ("transform", np.array([[1, 0, np.nan], [0, 1, 0], [0, 0, 1]]), "bad transform", "finite"),
        ("transform", np.full((3, 3), "x"), "bad transform", "numeric"),
    ],
)
def test_bad_npy(tmp_path, which, content, kind, reason):
    write_av1_map(tmp_path, "MIA", MIA, GOOD_RASTER, GOOD_SE2)
    target = tmp_path / (raster_name if which == "raster" else transform_name)("MIA", MIA)
    if isinstance(content, str):  # "truncated": the real file cut short
        data = target.read_bytes()
        target.write_bytes(data[: len(data) - 7])
    elif isinstance(content, bytes):
        target.write_bytes(content)
    else:
        target.write_bytes(_npy_bytes(content, tmp_path))
    with pytest.raises(DataError, match=reason) as e:
        load_av1_maps(tmp_path)
    assert e.value.kind == kind
    _one_line(e.value, target.name)


def test_writer_rejects_bad_arrays(tmp_path):
    with pytest.raises(ValueError, match="2-D"):
        write_av1_map(tmp_path, "PIT", PIT, np.zeros(4), np.eye(3))
    with pytest.raises(ValueError, match="SE"):
        write_av1_map(tmp_path, "PIT", PIT, np.zeros((4, 4)), np.diag([3.0, 3.0, 1.0]))
    with pytest.raises(ValueError, match="SE"):
        write_av1_map(tmp_path, "PIT", PIT, np.zeros((4, 4)), np.eye(2))
    assert not any(tmp_path.iterdir())


@pytest.mark.shared
def test_real_av1_maps():
    """The official map files, where someone has put them in ../shared (they are not there:
    the rasters are too large to publish in the shared data)."""
    folder = SHARED / "argoverse1"
    if not any(folder.glob("**/*_driveable_area_mat_2019_05_28.npy")):
        pytest.skip(f"no Argoverse 1 map files (*_driveable_area_mat_*.npy) under {folder}")
    maps = load_av1_maps(next(folder.glob("**/*_driveable_area_mat_2019_05_28.npy")).parent)
    assert set(maps) <= {"PIT", "MIA"} and maps
    for m in maps.values():
        assert m.resolution == pytest.approx(1.0) and 0.01 < m.drivable_share() < 0.9
