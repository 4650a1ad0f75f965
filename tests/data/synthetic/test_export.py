"""Synthetic scenes as Argoverse 1 CSVs (read back by the real parser) and the map's files."""

from __future__ import annotations

import re

import numpy as np
import pytest

import mpbench.data.av1 as av1
from mpbench.data.av1 import parse_av1_csv
from mpbench.data.bulk import LoadOptions
from mpbench.data.sources import load_source
from mpbench.data.synthetic import export
from mpbench.data.synthetic.scenes import make_scenes
from mpbench.data.synthetic.world import build_world
from mpbench.maps.av1 import load_av1_maps, se2_problem

UUID = re.compile(r"^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$")


@pytest.fixture
def syn_city(monkeypatch):
    """The parser accepts the synthetic city (whether or not av1.CITIES lists it already)."""
    monkeypatch.setattr(av1, "CITIES", (*av1.CITIES, "SYN"))


@pytest.fixture(scope="module")
def scenes():
    reqs = [(f"syn-x-{i:03d}", (11, i), None) for i in range(6)]
    reqs += [("syn-one", (11, 98), 1), ("syn-big", (11, 99), 300)]
    return make_scenes(build_world(0), reqs)


def _same(a, b):
    assert b.source == "av1" and b.map_ref is None
    assert (a.scene_id, a.city, a.t_obs, a.dt, a.focal, a.av) == (
        b.scene_id, b.city, b.t_obs, b.dt, b.focal, b.av,
    )  # fmt: skip
    np.testing.assert_array_equal(a.xy, b.xy)  # bit for bit, NaN where invalid
    np.testing.assert_array_equal(a.valid, b.valid)
    np.testing.assert_array_equal(a.timestamps, b.timestamps)
    assert list(a.track_ids) == list(b.track_ids)
    assert list(a.object_types) == list(b.object_types)
    np.testing.assert_array_equal(a.categories, b.categories)


def test_csv_format(scenes):
    text = export.av1_csv_bytes(scenes[0]).decode()
    lines = text.splitlines()
    assert lines[0] == "TIMESTAMP,TRACK_ID,OBJECT_TYPE,X,Y,CITY_NAME"
    rows = [ln.split(",") for ln in lines[1:]]
    assert len(rows) == scenes[0].valid.sum() and '"' not in text
    ts = [float(r[0]) for r in rows]
    assert ts == sorted(ts)
    assert all(
        UUID.match(r[1]) and r[2] in ("AGENT", "AV", "OTHERS") and r[5] == "SYN" for r in rows
    )
    assert rows[0][2] == "AV" and rows[0][1] == "00000000-0000-0000-0000-000000000000"


def test_csv_round_trip(scenes, tmp_path, syn_city):
    paths = export.write_av1_csvs(scenes, tmp_path)
    assert [p.name for p in paths] == [f"{s.scene_id}.csv" for s in scenes]
    for s, p in zip(scenes, paths, strict=True):
        _same(s, parse_av1_csv(str(p), p.read_bytes()))
    loaded = load_source(f"av1:{tmp_path}", options=LoadOptions(cache=False, progress=False))
    assert not loaded.rejected
    by_id = {s.scene_id: s for s in loaded.scenes}
    for s in scenes:
        _same(s, by_id[s.scene_id])


def test_parallel_write(scenes, tmp_path, monkeypatch, syn_city):
    monkeypatch.setattr(export, "PARALLEL_FROM", 4)
    paths = export.write_av1_csvs(scenes, tmp_path, workers=2)
    assert len(paths) == len(scenes)
    _same(scenes[3], parse_av1_csv(str(paths[3]), paths[3].read_bytes()))


def test_map_files_read_back_as_the_same_map(tmp_path):
    world = build_world(0)
    export.write_av1_map(tmp_path)
    assert se2_problem(export.av1_map_transform(0)) is None
    m = load_av1_maps(tmp_path)["SYN"]
    assert len(m.centerlines) == world.n_lanes
    lo, hi = np.array(world.map.bounds()[:2]), np.array(world.map.bounds()[2:])
    pts = np.random.default_rng(0).uniform(lo, hi, (20000, 2))
    np.testing.assert_array_equal(m.contains(pts), world.map.contains(pts))
    assert m.contains(world.pts).all()
