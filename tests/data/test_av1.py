"""Argoverse 1 CSV parser: valid files built in code, and real files from ../shared.

Broken files and the batched parser: test_av1_bad_input.py."""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest

from mpbench.core.scene import NO_CATEGORY, Scene
from mpbench.data import av1
from mpbench.data.av1 import DT, T_FUT, T_OBS, parse_av1_csv
from tests.data.av1_files import AGENT_ID, AV_ID, HEADER, OTHERS, Row, av1_csv, av1_rows, render
from tests.scenes import assert_same_scene

NAME = "some/dir/data/123.csv"


def parse(data: bytes, name: str = NAME) -> Scene:
    return parse_av1_csv(name, data)


def _rows_of(rows: list[Row], track: str) -> list[Row]:
    return [r for r in rows if r[1] == track]


# ---------------------------------------------------------------- a valid file


def test_valid_shapes_and_steps():
    rows = av1_rows()
    scene = parse(render(rows))
    n_tracks = 2 + len(OTHERS)
    assert scene.source == "av1" and scene.city == "PIT"
    assert scene.xy.shape == (n_tracks, 50, 2) and scene.xy.dtype == np.float64
    assert scene.valid.shape == (n_tracks, 50) and scene.valid.dtype == bool
    assert scene.t_obs == T_OBS == 20 and scene.t_fut == T_FUT == 30 and scene.has_future
    assert scene.dt == DT == 0.1
    assert scene.n_agents == n_tracks
    assert scene.categories.dtype == np.int8 and (scene.categories == NO_CATEGORY).all()
    assert scene.map_ref is None
    assert not scene.timing.irregular


def test_valid_track_ids_types_and_indices():
    scene = parse(av1_csv())
    assert set(scene.track_ids) == {AGENT_ID, AV_ID, *OTHERS}
    assert len(set(scene.track_ids)) == scene.n_agents
    assert scene.track_ids[scene.focal] == AGENT_ID
    assert scene.object_types[scene.focal] == "AGENT"
    assert scene.av >= 0 and scene.track_ids[scene.av] == AV_ID
    assert scene.object_types[scene.av] == "AV"
    for tid, otype in zip(scene.track_ids, scene.object_types, strict=True):
        assert otype == {AGENT_ID: "AGENT", AV_ID: "AV"}.get(tid, "OTHERS")


def test_valid_mask_and_exact_coordinates():
    rows = av1_rows()
    scene = parse(render(rows))
    expected_valid = np.zeros_like(scene.valid)
    ts_index = {t: i for i, t in enumerate(scene.timestamps)}
    for ts, tid, _, x, y, _ in rows:
        a = int(np.flatnonzero(scene.track_ids == tid)[0])
        s = ts_index[float(ts)]
        expected_valid[a, s] = True
        # Exact: the float64 the written string stands for, not a float32 rounding of it.
        assert scene.xy[a, s, 0] == float(x) and scene.xy[a, s, 1] == float(y)
    np.testing.assert_array_equal(scene.valid, expected_valid)
    assert scene.valid.sum() == len(rows)
    assert np.isnan(scene.xy[~scene.valid]).all()
    assert np.isfinite(scene.xy[scene.valid]).all()
    assert scene.valid[scene.focal].all() and scene.valid[scene.av].all()
    for tid, steps in OTHERS.items():
        a = int(np.flatnonzero(scene.track_ids == tid)[0])
        np.testing.assert_array_equal(np.flatnonzero(scene.valid[a]), steps)


def test_valid_timestamps_sorted_unique():
    rows = av1_rows()
    scene = parse(render(rows))
    expected = np.array(sorted({float(r[0]) for r in rows}))
    assert scene.timestamps.dtype == np.float64 and scene.timestamps.shape == (50,)
    np.testing.assert_array_equal(scene.timestamps, expected)
    assert np.all(np.diff(scene.timestamps) > 0)


@pytest.mark.parametrize(
    ("name", "scene_id"),
    [
        ("some/dir/data/123.csv", "123"),
        ("/abs/path/data/4791.csv", "4791"),
        ("3700.csv", "3700"),
        ("C:\\data\\2645.csv", "2645"),
        ("data/55.CSV", "55"),
    ],
)
def test_scene_id_is_file_stem(name, scene_id):
    assert parse(av1_csv(), name).scene_id == scene_id
    assert av1.scene_id_of(name) == scene_id


@pytest.mark.parametrize("seed", range(3))
def test_shuffled_rows_give_the_same_scene(seed):
    rows = av1_rows(seed=seed)
    shuffled = rows[:]
    random.Random(seed).shuffle(shuffled)
    assert shuffled != rows
    assert_same_scene(parse(render(rows)), parse(render(shuffled)), same_order=False)


def test_crlf_and_no_trailing_newline():
    rows = av1_rows()
    ref = parse(render(rows))
    assert_same_scene(ref, parse(render(rows, newline="\r\n")))
    assert_same_scene(ref, parse(render(rows).rstrip(b"\n")))


def test_columns_in_another_order():
    rows = av1_rows()
    order = [5, 3, 1, 0, 4, 2]
    header = ",".join(HEADER.split(",")[i] for i in order)
    permuted = [[r[i] for i in order] for r in rows]
    assert_same_scene(parse(render(rows)), parse(render(permuted, header)))


def test_test_split_has_no_future():
    rows = av1_rows(n_steps=20)
    scene = parse(render(rows))
    assert scene.t_obs == 20 and scene.t_fut == 0 and not scene.has_future
    assert scene.xy.shape == (scene.n_agents, 20, 2)
    assert scene.xy_fut.shape == (scene.n_agents, 0, 2)
    # The future-only track has no row: it is not in the scene.
    assert "00000000-0000-0000-0000-000000001003" not in set(scene.track_ids)
    assert scene.valid.sum() == len(rows)


def test_without_av():
    rows = [r for r in av1_rows() if r[2] != "AV"]
    scene = parse(render(rows))
    assert scene.av == -1 and AV_ID not in set(scene.track_ids)
    assert scene.track_ids[scene.focal] == AGENT_ID


def test_agent_with_a_gap_elsewhere_is_fine():
    rows = av1_rows()
    agent = _rows_of(rows, AGENT_ID)
    rows = [r for r in rows if r not in (agent[5], agent[30])]
    scene = parse(render(rows))
    assert scene.valid[scene.focal].sum() == 48
    assert not scene.valid[scene.focal, 5] and not scene.valid[scene.focal, 30]


# ---------------------------------------------------------------- timing


def test_irregular_timing_is_reported():
    scene = parse(av1_csv(gap_after=30, gap=0.3))
    assert scene.timing.irregular
    assert scene.timing.max_gap == pytest.approx(0.3, abs=1e-6)
    assert scene.t_obs == 20 and scene.t_fut == 30  # reported, not rejected
    gaps = np.diff(scene.timestamps)
    assert int(np.argmax(gaps)) == 30


def test_regular_timing_with_jitter():
    timing = parse(av1_csv()).timing
    assert not timing.irregular
    assert 0.08 < timing.min_gap <= timing.max_gap < 0.12
    assert timing.span == pytest.approx(4.9, abs=0.15)


# ---------------------------------------------------------------- real data

SAMPLE_DIR = (
    Path(__file__).resolve().parents[2].parent
    / "shared"
    / "data"
    / "argoverse1"
    / "forecasting_sample"
    / "data"
)
#: sequence -> (city, number of tracks), as argoverse-api's tutorial lists them.
REAL = {
    "2645": ("MIA", 24),
    "3700": ("PIT", 32),
    "3828": ("MIA", 45),
    "3861": ("PIT", 5),
    "4791": ("MIA", 60),
}


def _real_path(seq: str) -> Path:
    path = SAMPLE_DIR / f"{seq}.csv"
    if not path.is_file():
        pytest.skip(f"Argoverse 1 sample sequence {path} not found (../shared data absent)")
    return path


@pytest.fixture(scope="module", params=sorted(REAL))
def real(request):
    """(path, Scene) of one real Argoverse 1 sample sequence."""
    path = _real_path(request.param)
    return path, parse_av1_csv(str(path), path.read_bytes())


@pytest.mark.shared
def test_real_city_and_track_count(real):
    path, scene = real
    city, n_tracks = REAL[path.stem]
    assert scene.scene_id == path.stem
    assert scene.city == city and scene.n_agents == n_tracks
    assert scene.t_obs == 20 and scene.t_fut == 30 and scene.xy.shape == (n_tracks, 50, 2)
    assert scene.object_types[scene.focal] == "AGENT"
    assert scene.av >= 0 and scene.object_types[scene.av] == "AV"
    assert (scene.object_types == "AGENT").sum() == 1


@pytest.mark.shared
def test_real_matches_pandas(real):
    pd = pytest.importorskip("pandas")
    path, scene = real
    df = pd.read_csv(path)
    assert set(df["TRACK_ID"]) == set(scene.track_ids)
    assert scene.valid.sum() == len(df)
    np.testing.assert_array_equal(scene.timestamps, np.unique(df["TIMESTAMP"].to_numpy()))
    for tid, group in df.groupby("TRACK_ID"):
        group = group.sort_values("TIMESTAMP", kind="stable")
        a = int(np.flatnonzero(scene.track_ids == tid)[0])
        ref = group[["X", "Y"]].to_numpy(np.float64)
        np.testing.assert_array_equal(scene.xy[a][scene.valid[a]], ref)
        np.testing.assert_array_equal(
            scene.timestamps[scene.valid[a]], group["TIMESTAMP"].to_numpy()
        )
        assert scene.object_types[a] == group["OBJECT_TYPE"].iloc[0]
    agent = df[df["OBJECT_TYPE"] == "AGENT"]
    assert agent["TRACK_ID"].nunique() == 1
    assert scene.track_ids[scene.focal] == agent["TRACK_ID"].iloc[0]
    assert scene.valid[scene.focal].sum() == 50 == len(agent)


@pytest.mark.shared
def test_real_batch_equals_single_parses():
    paths = [_real_path(seq) for seq in sorted(REAL)]
    items = [(str(p), p.read_bytes()) for p in paths]
    out = av1.parse_av1_batch(items)
    for (name, data), got in zip(items, out, strict=True):
        assert_same_scene(got, parse_av1_csv(name, data))
