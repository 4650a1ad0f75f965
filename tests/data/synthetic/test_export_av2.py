"""Synthetic scenes as Argoverse 2 scenarios and map archives, read back by the real loader."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import shapely

from mpbench.core.errors import MpbenchError
from mpbench.core.scene import Scene
from mpbench.core.task import AV2
from mpbench.data.av2 import parse_av2_parquet
from mpbench.data.bulk import LoadOptions
from mpbench.data.sources import load_source
from mpbench.data.synthetic import av2_map, export, export_av2
from mpbench.data.synthetic.scenes import make_scenes, settings_for
from mpbench.data.synthetic.world import build_world
from mpbench.maps.cities import city_code
from mpbench.maps.provider import open_maps

REAL = Path(__file__).resolve().parents[3].parent / "shared/data/argoverse2/scenarios"
OFF = LoadOptions(cache=False, workers=1, progress=False)


@pytest.fixture(scope="module")
def scenes() -> list[Scene]:
    reqs = [(f"syn-av2-{i}", (41, i), None) for i in range(4)]
    reqs += [("syn-one", (41, 98), 1), ("syn-two", (41, 99), 2), ("syn-big", (41, 97), 150)]
    return make_scenes(build_world(0), reqs, settings_for(AV2.t_obs, AV2.horizon))


@pytest.fixture(scope="module")
def written(scenes, tmp_path_factory) -> tuple[Path, list[Path]]:
    folder = tmp_path_factory.mktemp("av2") / "val"
    return folder, export_av2.write_av2_scenarios(scenes, folder)


def _read_back(path: Path) -> Scene:
    return parse_av2_parquet(str(path), path.read_bytes())


def _same(a: Scene, b: Scene, observed_only: bool = False) -> None:
    """b is a read back: equal to a but for source, city and map, and cut to its observation."""
    t = a.t_obs if observed_only else a.xy.shape[1]
    assert (b.source, b.city, city_code(b.city)) == ("av2", "synthetic", a.city)
    assert (b.scene_id, b.t_obs, b.dt) == (a.scene_id, a.t_obs, a.dt)
    assert b.xy.shape[1] == t and b.has_future == (not observed_only)
    assert b.track_ids[b.focal] == a.track_ids[a.focal] and (a.av < 0) == (b.av < 0)
    assert a.av < 0 or b.track_ids[b.av] == a.track_ids[a.av] == "AV"
    # Tracks never seen in the observed steps are not in a test file.
    keep = a.valid[:, :t].any(axis=1)
    np.testing.assert_array_equal(b.track_ids, a.track_ids[keep])
    np.testing.assert_array_equal(b.object_types, a.object_types[keep])
    np.testing.assert_array_equal(b.categories, a.categories[keep])
    np.testing.assert_array_equal(b.valid, a.valid[keep, :t])
    np.testing.assert_array_equal(b.xy, a.xy[keep, :t])  # float64 both ways: bit for bit
    np.testing.assert_allclose(b.timestamps, a.timestamps[:t], rtol=0, atol=1e-6)
    assert b.map_ref == str(Path(b.map_ref).parent / f"log_map_archive_{a.scene_id}.json")


def test_the_files_are_those_of_argoverse_2(written):
    folder, paths = written
    names = sorted(p.name for p in folder.rglob("*") if p.is_file())
    assert [p.parent.parent for p in paths] == [folder] * len(paths)
    assert len(names) == 2 * len(paths) and not [n for n in names if n.endswith(".tmp")]
    for p in paths:
        sid = p.parent.name
        assert p.name == f"scenario_{sid}.parquet"
        assert (p.parent / f"log_map_archive_{sid}.json").is_file()
    table = pq.read_table(paths[0])
    assert table.schema.remove_metadata() == export_av2.SCHEMA
    steps = table["timestep"].to_numpy()
    tracks = table["track_id"].to_numpy(zero_copy_only=False)
    assert (np.diff(steps)[tracks[1:] == tracks[:-1]] == 1).all()  # grouped by track, in order
    assert tracks[-1] == "AV" and table["observed"].to_numpy().tolist() == (steps < 50).tolist()


@pytest.mark.shared
def test_columns_and_map_keys_match_the_real_files(written):
    real = sorted(REAL.glob("*/scenario_*.parquet"))
    if not real:
        pytest.skip(f"no real Argoverse 2 scenario under {REAL}")
    _, paths = written
    ours, theirs = pq.ParquetFile(paths[0]), pq.ParquetFile(real[0])
    assert ours.schema_arrow.remove_metadata() == theirs.schema_arrow.remove_metadata()
    assert ours.metadata.format_version == theirs.metadata.format_version
    mine = json.loads(next(paths[0].parent.glob("log_map_archive_*.json")).read_text())
    real_map = json.loads(next(real[0].parent.glob("log_map_archive_*.json")).read_text())
    assert list(mine) == list(real_map)
    for layer in ("drivable_areas", "lane_segments"):
        assert list(next(iter(mine[layer].values()))) == list(next(iter(real_map[layer].values())))
    point = next(iter(mine["drivable_areas"].values()))["area_boundary"][0]
    assert list(point) == list(next(iter(real_map["drivable_areas"].values()))["area_boundary"][0])


def test_scenarios_read_back_as_the_scenes(scenes, written):
    _, paths = written
    for s, p in zip(scenes, paths, strict=True):
        _same(s, _read_back(p))
    loaded = load_source(f"av2:{written[0]}", options=OFF)
    assert not loaded.rejected and len(loaded.scenes) == len(scenes)
    by_id = {s.scene_id: s for s in loaded.scenes}
    for s in scenes:
        _same(s, by_id[s.scene_id])


def test_a_test_split_holds_the_observed_steps_only(scenes, tmp_path):
    (path,) = export_av2.write_av2_scenarios(scenes[:1], tmp_path, observed_only=True)
    table = pq.read_table(path)
    assert table["timestep"].to_numpy().max() == 49 and table["observed"].to_numpy().all()
    assert table["num_timestamps"][0].as_py() == 110  # as Argoverse 2's test files
    _same(scenes[0], _read_back(path), observed_only=True)


def test_each_scene_has_its_own_map_covering_it(scenes, written):
    _, paths = written
    auto = open_maps("auto")
    world = build_world(0)
    for s, p in zip(scenes, paths, strict=True):
        back = _read_back(p)
        hit = auto.lookup(back)
        assert hit.map is not None and hit.map.city == "SYN"
        assert hit.map.contains(back.xy[back.focal]).all()  # the focal track, every step
        archive = json.loads(Path(back.map_ref).read_text())
        rings = [
            np.array([[q["x"], q["y"]] for q in a["area_boundary"]])
            for a in archive["drivable_areas"].values()
        ]
        assert all(len(r) >= 3 and shapely.Polygon(r).area > 0 for r in rings)
        assert all((r[0] != r[-1]).any() for r in rings)  # as the real ones: not closed
        # The pieces are the world's drivable area within the box, with no holes filled in.
        x0, y0, x1, y1 = av2_map.archive_box(s)
        pts = np.random.default_rng(1).uniform((x0, y0), (x1, y1), (5000, 2))
        assert (hit.map.contains(pts) == world.map.contains(pts)).mean() > 0.98
        assert len(hit.map.centerlines) == len(archive["lane_segments"])


def test_lane_segments_hold_the_lane_graph():
    world = build_world(0)
    segs = av2_map.lane_segments(0)
    assert len(segs) == world.n_lanes
    for i, seg in enumerate(segs):
        assert seg["id"] == i and seg["lane_type"] == "VEHICLE"
        for j in seg["successors"]:
            assert i in segs[j]["predecessors"]
        for side, other in (("left", "right"), ("right", "left")):
            j = seg[f"{side}_neighbor_id"]
            if j is not None:  # a neighbour going the same way, side by side
                assert segs[j][f"{other}_neighbor_id"] == i
                gap = np.hypot(*(world.lane(i)[0] - world.lane(j)[0]))
                assert gap == pytest.approx(world.settings.lane_width_m, abs=0.2)
        centre = np.array([[q["x"], q["y"]] for q in seg["centerline"]])
        left = np.array([[q["x"], q["y"]] for q in seg["left_lane_boundary"]])
        width = shapely.LineString(left).distance(shapely.Point(centre[len(centre) // 2]))
        assert width == pytest.approx(world.settings.lane_width_m / 2, abs=0.1)
    assert {s["is_intersection"] for s in segs} == {True, False}


def test_motion_is_taken_from_positions():
    t = 5
    xy = np.zeros((2, t, 2))
    xy[0, :, 0] = 2.0 * 0.1 * np.arange(t)  # 2 m/s along +x
    xy[1] = 7.0  # still
    s = Scene(
        source="synthetic", scene_id="m", city="SYN", xy=xy, valid=np.ones((2, t), bool),
        t_obs=3, track_ids=np.array(["1", "AV"]), object_types=np.array(["vehicle"] * 2),
        categories=np.array([3, 1], np.int8), focal=0, av=1,
        timestamps=10.0 + 0.1 * np.arange(t), dt=0.1,
    )  # fmt: skip
    heading, vel = export_av2.motion(s)
    np.testing.assert_allclose(vel[0], [[2.0, 0.0]] * t, atol=1e-9)
    np.testing.assert_allclose(heading[0], 0.0, atol=1e-9)
    np.testing.assert_array_equal(vel[1], 0.0)
    np.testing.assert_array_equal(heading[1], 0.0)
    xy[0] = xy[0][:, ::-1]  # along +y, then stopping for the last two steps
    xy[0, 3:] = xy[0, 2]
    heading, vel = export_av2.motion(s)
    np.testing.assert_allclose(heading[0], np.pi / 2)  # carried over where it stands


def test_parallel_writing_writes_the_same(scenes, tmp_path, monkeypatch):
    monkeypatch.setattr(export, "PARALLEL_FROM", 4)
    paths = export_av2.write_av2_scenarios(scenes, tmp_path, workers=2)
    assert [p.parent.name for p in paths] == [s.scene_id for s in scenes]
    _same(scenes[3], _read_back(paths[3]))


def test_an_irregular_clock_cannot_be_written(scenes, tmp_path):
    s = scenes[0]
    ts = s.timestamps.copy()
    ts[10:] += 0.2
    with pytest.raises(MpbenchError, match=f"scene {s.scene_id}: its time steps") as e:
        export_av2.scenario_table(replace(s, timestamps=ts))
    assert "\n" not in str(e.value)
