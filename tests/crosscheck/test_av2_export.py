"""The synthetic world exported as Argoverse 2 (`mpbench data export --format av2`,
`mpbench.data.synthetic.export_av2` and `av2_map`) read by av2-api: the scenarios by
`load_argoverse_scenario_parquet`, the map archives by `ArgoverseStaticMap.from_json`, each holding
what mpbench wrote."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely

from mpbench.cli import main
from mpbench.core.scene import Scene
from mpbench.core.task import AV2
from mpbench.data.av2 import parse_av2_parquet
from mpbench.data.bulk import LoadOptions
from mpbench.data.sources import load_source
from mpbench.data.synthetic import av2_map
from mpbench.data.synthetic.export_av2 import CITY, motion
from mpbench.data.synthetic.world import build_world
from tests.crosscheck.official import (
    MAP_API,
    SERIALIZATION,
    TIMESTAMP_ATOL_S,
    assert_same_scenario,
    load_scenario,
    official,
)

SOURCE = "synthetic:scenes=10,agents=4"  #: train 8, val 1, test 1
SPLITS = ("train", "val", "test")
#: The drivable area written (cut into hole-free pieces, rounded to the centimetre, slivers
#: under av2_map.MIN_AREA_M2 dropped) against the world's: this share of its area may differ.
AREA_REL_TOL = 1e-3
#: Lane boundaries lie half a lane width either side of the centre line, each simplified to
#: within av2_map.SIMPLIFY_M and rounded: av2-api's centre line (their midpoints) lies this close
#: to the world's lane.
CENTRELINE_TOL_M = 0.15


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> tuple[Path, dict[str, list[Scene]]]:
    """The export folder (train/, val/, test/) written through the CLI, and the scenes it was
    made of, by split (from the cache the export filled)."""
    official(SERIALIZATION)
    out, cache = tmp_path_factory.mktemp("export"), tmp_path_factory.mktemp("cache")
    argv = ["data", "export", SOURCE, "--format", "av2", "--out", str(out)]
    assert main([*argv, "--cache-dir", str(cache), "--workers", "1"]) == 0
    opts = LoadOptions(cache_dir=cache, workers=1, progress=False, task=AV2)
    return out, {sp: list(load_source(SOURCE, sp, opts).scenes) for sp in SPLITS}


def _files(out: Path, scene: Scene, split: str) -> tuple[Path, Path]:
    here = out / split / scene.scene_id
    return (
        here / f"scenario_{scene.scene_id}.parquet",
        here / f"log_map_archive_{scene.scene_id}.json",
    )


def _each(exported):
    out, scenes = exported
    for split in SPLITS:
        for scene in scenes[split]:
            yield split, scene, *_files(out, scene, split)


def _world_seed(scene: Scene) -> int:
    return int(scene.map_ref.split("seed=", 1)[1])


def test_scenarios_hold_what_mpbench_wrote(exported):
    """Every track of every scene, by av2-api: ids, object types, categories, steps, positions
    (bit for bit), heading and velocity (`export_av2.motion`), observed flags, the focal track,
    the city and timestamps; a test scenario its observed steps only, as Argoverse 2's. mpbench's
    own reader gives the same."""
    n = 0
    for split, scene, path, _ in _each(exported):
        scenario = load_scenario(path)
        t = scene.t_obs if split == "test" else scene.xy.shape[1]
        assert (scenario.scenario_id, scenario.city_name) == (scene.scene_id, CITY)
        assert scenario.focal_track_id == scene.track_ids[scene.focal]
        assert len(scenario.timestamps_ns) == scene.xy.shape[1]  # the whole scene's, as the real
        np.testing.assert_allclose(
            np.asarray(scenario.timestamps_ns[:t]) / 1e9,
            scene.timestamps[:t],
            atol=TIMESTAMP_ATOL_S,
        )
        heading, velocity = motion(scene)
        index = {tid: i for i, tid in enumerate(scene.track_ids)}
        held = scene.valid[:, :t].any(axis=1)
        assert sorted(tr.track_id for tr in scenario.tracks) == sorted(scene.track_ids[held])
        for track in scenario.tracks:
            i = index[track.track_id]
            steps = np.array([o.timestep for o in track.object_states])
            np.testing.assert_array_equal(steps, np.flatnonzero(scene.valid[i, :t]))
            states = track.object_states
            np.testing.assert_array_equal([o.position for o in states], scene.xy[i, steps])
            np.testing.assert_array_equal([o.heading for o in states], heading[i, steps])
            np.testing.assert_array_equal([o.velocity for o in states], velocity[i, steps])
            np.testing.assert_array_equal([o.observed for o in states], steps < scene.t_obs)
            assert track.object_type.value == scene.object_types[i]
            assert track.category.value == scene.categories[i]
        assert_same_scenario(parse_av2_parquet(str(path), path.read_bytes()), scenario)
        n += 1
    assert n == 10


def test_map_archives_hold_what_mpbench_wrote(exported):
    """Each scene's archive, by av2-api: drivable areas present, their union the world's drivable
    area in the scene's box (`av2_map.archive_box`); lane segments present, every lane of the
    world reaching into the box, each with the boundaries, marks, type, neighbours, predecessors
    and successors mpbench made (`av2_map.lane_segments`), its centre line (av2-api's, from the
    boundaries) on the world's lane; no pedestrian crossings (the world has none)."""
    map_api = official(MAP_API)
    made_by_seed: dict[int, list[dict]] = {}
    for _, scene, _, archive in _each(exported):
        static = map_api.ArgoverseStaticMap.from_json(archive)
        assert static.log_id == scene.scene_id
        areas = static.get_scenario_vector_drivable_areas()
        assert areas and static.vector_lane_segments and not static.vector_pedestrian_crossings
        box = av2_map.archive_box(scene)
        seed = _world_seed(scene)
        theirs = shapely.union_all([shapely.Polygon(a.xyz[:, :2]) for a in areas])
        world_area = shapely.clip_by_rect(av2_map.drivable_area(seed), *box)
        assert (
            shapely.symmetric_difference(theirs, world_area).area < AREA_REL_TOL * world_area.area
        )
        world = build_world(seed)
        lane_of_point = np.repeat(np.arange(world.n_lanes), world.n)
        x0, y0, x1, y1 = box
        p = world.pts
        inside = (p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)
        assert sorted(static.get_scenario_lane_segment_ids()) == sorted(
            np.unique(lane_of_point[inside]).tolist()
        )
        if seed not in made_by_seed:  # 0.4 s a call
            made_by_seed[seed] = av2_map.lane_segments(seed)
        made = made_by_seed[seed]
        for i, seg in static.vector_lane_segments.items():
            _assert_same_lane(seg, made[i])
            centre = static.get_lane_segment_centerline(i)[:, :2]
            lane = shapely.LineString(world.lane(i))
            assert shapely.distance(lane, shapely.points(centre)).max() < CENTRELINE_TOL_M, i


def _xyz(points: list[dict]) -> np.ndarray:
    return np.array([[q["x"], q["y"], q["z"]] for q in points], np.float64)


def _assert_same_lane(seg, made: dict) -> None:
    """One of av2-api's `LaneSegment`s against the segment mpbench made."""
    assert seg.id == made["id"] and seg.lane_type.value == made["lane_type"]
    assert seg.is_intersection == made["is_intersection"]
    np.testing.assert_array_equal(seg.left_lane_boundary.xyz, _xyz(made["left_lane_boundary"]))
    np.testing.assert_array_equal(seg.right_lane_boundary.xyz, _xyz(made["right_lane_boundary"]))
    assert seg.left_mark_type.value == made["left_lane_mark_type"]
    assert seg.right_mark_type.value == made["right_lane_mark_type"]
    assert seg.left_neighbor_id == made["left_neighbor_id"]
    assert seg.right_neighbor_id == made["right_neighbor_id"]
    assert seg.predecessors == made["predecessors"] and seg.successors == made["successors"]
