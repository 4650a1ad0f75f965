"""`--map` specs: which map serves which scene, and why a scene has none."""

from __future__ import annotations

import dataclasses
import gc
import weakref

import numpy as np
import pytest

from mpbench.core.errors import DataError, MpbenchError
from mpbench.maps.coverage import coverage_rows, measure_coverage
from mpbench.maps.provider import AV2_MAP_CACHE, FirstOf, MapSet, _av2_map, open_maps
from mpbench.maps.raster import DrivableMap
from tests.maps.test_av2_maps import square, write
from tests.maps.test_osm import write_graph
from tests.scenes import make_scene

ORIGIN = (4123.4567891, 1987.6543219)  # tests.scenes' default city-frame origin


def square_map(city: str, centre, half: float, source: str) -> DrivableMap:
    m = DrivableMap.empty(
        city,
        (centre[0] - half, centre[1] - half, centre[0] + half, centre[1] + half),
        1.0,
        source=source,
    )
    m.raster[:] = True
    return m


@pytest.fixture
def osm_dir(tmp_path):
    x, y = ORIGIN  # a grid of roads 50 m apart, 600 m across, around the scenes' origin
    roads = [((x - 300, y + dy), (x + 300, y + dy)) for dy in range(-300, 301, 50)]
    roads += [((x + dx, y - 300), (x + dx, y + 300)) for dx in range(-300, 301, 50)]
    write_graph(tmp_path / "osm" / "PIT.json", roads)
    write_graph(tmp_path / "osm" / "MIA.json", [((0.0, 0.0), (100.0, 0.0))])
    return tmp_path / "osm"


def test_city_and_coverage():
    here = square_map("PIT", ORIGIN, 500, "here")
    far = square_map("PIT", (0, 0), 50, "far")
    mia = square_map("MIA", ORIGIN, 500, "mia")
    scene = make_scene()
    assert MapSet("x", [far, here]).lookup(scene).map is here
    miss = MapSet("x", [far]).lookup(scene)
    assert miss.map is None and "outside" in miss.reason
    other = MapSet("x", [mia]).lookup(scene)
    assert other.map is None and "city PIT" in other.reason and "MIA" in other.reason


def test_first_of_takes_the_first_that_serves():
    a = MapSet("a", [square_map("PIT", (0, 0), 10, "a")])
    b = MapSet("b", [square_map("PIT", ORIGIN, 500, "b")])
    hit = FirstOf("a+b", [a, b]).lookup(make_scene())
    assert hit.map is not None and hit.reason == "b"


def test_osm_spec_and_disk_cache(osm_dir, tmp_path):
    cache = tmp_path / "cache"
    first = open_maps(f"osm:{osm_dir},half_width=4", cache)
    assert sorted(m.city for m in first.maps) == ["MIA", "PIT"]
    assert len(list(cache.glob("map-*.npz"))) == 2
    again = open_maps(f"osm:{osm_dir},half_width=4", cache)
    for a, b in zip(first.maps, again.maps, strict=True):
        np.testing.assert_array_equal(a.raster, b.raster)
        np.testing.assert_array_equal(a.city_to_pixel, b.city_to_pixel)
        assert a.source == b.source
        assert len(a.centerlines) == len(b.centerlines) > 0
        for la, lb in zip(a.centerlines, b.centerlines, strict=True):
            np.testing.assert_array_equal(la, lb)
    # a scene on the road has a map, and its focal agent's last position is on it
    scene = make_scene(with_gaps=False)
    hit = again.lookup(scene)
    assert hit.map is not None and "half-width 4 m" in hit.reason


def test_coverage_counts(osm_dir, tmp_path):
    scenes = [make_scene(seed=i) for i in range(3)]
    scenes.append(make_scene(origin=(-9000.0, -9000.0)))
    cov = measure_coverage(scenes, open_maps(f"osm:{osm_dir}", tmp_path / "c"))
    assert cov.scenes == 4 and cov.with_map == 3 and sum(cov.no_map.values()) == 1
    assert cov.obs_points == 3 * 20 and cov.fut_points == 3 * 30
    assert 0 <= cov.obs_inside <= cov.obs_points
    labels = [r[0] for r in coverage_rows(cov)]
    assert "scenes with a map" in labels and any(lbl.startswith("  no map:") for lbl in labels)


def test_auto_and_none():
    scene = make_scene()
    assert "carry no map" in open_maps("auto").lookup(scene).reason
    assert open_maps("none").lookup(scene).map is None


@pytest.mark.parametrize(
    "spec",
    [
        "foo:bar",
        "osm",
        "osm:",
        "osm:{d},half_width=0",
        "osm:{d},half_width=-2",
        "osm:{d},half_width=x",
        "osm:{d},width=3",
        "av2:{d},half_width=3",
    ],
)
def test_bad_specs(spec, osm_dir):
    with pytest.raises(MpbenchError) as e:
        open_maps(spec.format(d=osm_dir))
    assert "--map" in str(e.value) and "\n" not in str(e.value)


def test_missing_map_folder(tmp_path):
    with pytest.raises(DataError) as e:
        open_maps(f"osm:{tmp_path / 'nope'}")
    assert e.value.kind == "not found"


def test_the_disk_cache_keeps_centre_lines(osm_dir, tmp_path):
    """A second open reads the cache file (the build is not called) and gets the lines back."""
    from mpbench.maps.osm import load_osm_map
    from mpbench.maps.provider import _cached_map

    path = osm_dir / "PIT.json"
    built = _cached_map(path, "t", lambda: load_osm_map(path, 4.0), tmp_path)

    def fail():
        raise AssertionError("built again instead of read from the cache")

    read = _cached_map(path, "t", fail, tmp_path)
    assert [c.tolist() for c in read.centerlines] == [c.tolist() for c in built.centerlines]
    np.testing.assert_array_equal(read.raster, built.raster)


def _av2_scenes(folder, n: int) -> list:
    """n scenes of source av2, each with a map archive of its own: a drivable square around the
    scene's origin, distinct per scene."""
    scenes = []
    for i in range(n):
        x, y = ORIGIN[0] + 100 * i, ORIGIN[1]
        areas = {"1": {"area_boundary": square(x - 60, y - 60, x + 60, y + 60), "id": 1}}
        path = write(folder / f"log_map_archive_{i:04d}.json", {"drivable_areas": areas})
        s = make_scene(origin=(x, y), scene_id=f"s{i}")
        scenes.append(dataclasses.replace(s, source="av2", map_ref=str(path)))
    return scenes


def test_av2_maps_stay_within_the_lru_bound(tmp_path):
    """Looking up every scene's own map (more maps than the bound), chunk by chunk as a run
    does, keeps at most AV2_MAP_CACHE of them alive; the least recently used go first."""
    from mpbench.data.evalset import maps_of

    _av2_map.cache_clear()
    n = AV2_MAP_CACHE + 6
    scenes = _av2_scenes(tmp_path, n)
    provider, alive = open_maps("auto"), []
    for i in range(0, n, 8):
        chunk_maps = maps_of(scenes[i : i + 8], provider)
        alive += [weakref.ref(m) for m in chunk_maps]
    del chunk_maps
    gc.collect()
    assert sum(r() is not None for r in alive) == AV2_MAP_CACHE
    assert all(r() is None for r in alive[: n - AV2_MAP_CACHE])
    assert provider.lookup(scenes[-1]).map is alive[-1]()
    _av2_map.cache_clear()
