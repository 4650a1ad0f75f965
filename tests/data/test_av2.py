"""Argoverse 2 scenario loader: real scenarios from ../shared, and bad files built in code."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

from mpbench.core.errors import DataError
from mpbench.core.scene import FOCAL_TRACK, SCORED_TRACK, TRACK_FRAGMENT, UNSCORED_TRACK
from mpbench.data.av2 import (
    DT,
    T_FUT,
    T_OBS,
    parse_av2_parquet,
)
from mpbench.data.files import list_files

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"
AV2_DIR = SHARED / "argoverse2" / "scenarios"
#: scenario id prefix -> (city, has a future): the four scenarios in ../shared.
REAL = {
    "0a1e6f0a": ("austin", True),  # the av2-api test scenario
    "0a0a2bb7": ("pittsburgh", True),  # train
    "00a0ec58": ("washington-dc", True),  # val
    "0a0af725": ("austin", False),  # test split: 50 observed steps only
}


def _real_files() -> list[Path]:
    return sorted(AV2_DIR.glob("*/scenario_*.parquet")) if AV2_DIR.is_dir() else []


@pytest.fixture(scope="module", params=sorted(REAL))
def real(request):
    """(path, Scene, raw pyarrow table) of one real scenario."""
    hits = [p for p in _real_files() if p.name.startswith(f"scenario_{request.param}")]
    if not hits:
        pytest.skip(f"Argoverse 2 scenario {request.param}… not found under {AV2_DIR}")
    path = hits[0]
    return path, parse_av2_parquet(str(path), path.read_bytes()), pq.read_table(path)


# ---------------------------------------------------------------- real data


@pytest.mark.shared
def test_real_agents_and_indices(real):
    _, scene, table = real
    city, has_future = REAL[scene.scene_id[:8]]
    assert scene.source == "av2" and scene.city == city
    assert scene.scene_id == table["scenario_id"][0].as_py()
    assert scene.n_agents == len(pc.unique(table["track_id"]))
    assert scene.track_ids[scene.focal] == table["focal_track_id"][0].as_py()
    assert scene.categories[scene.focal] == FOCAL_TRACK
    assert scene.av >= 0 and scene.track_ids[scene.av] == "AV"
    assert scene.valid.sum() == table.num_rows
    assert scene.valid[scene.focal, T_OBS - 1]
    assert scene.t_obs == T_OBS and scene.t_fut == (T_FUT if has_future else 0)
    assert scene.has_future == has_future
    assert scene.xy.dtype == np.float64 and scene.categories.dtype == np.int8
    assert set(np.unique(scene.categories)) <= {
        TRACK_FRAGMENT,
        UNSCORED_TRACK,
        SCORED_TRACK,
        FOCAL_TRACK,
    }
    assert np.isnan(scene.xy[~scene.valid]).all() and np.isfinite(scene.xy[scene.valid]).all()


@pytest.mark.shared
def test_real_focal_xy_equals_raw_rows(real):
    _, scene, table = real
    rows = table.filter(pc.equal(table["track_id"], scene.track_ids[scene.focal]))
    steps = rows["timestep"].to_numpy()
    raw = np.stack([rows["position_x"].to_numpy(), rows["position_y"].to_numpy()], -1)
    np.testing.assert_array_equal(scene.xy[scene.focal, steps], raw)  # exact, float64
    first = table.slice(0, 1).to_pylist()[0]  # the first row belongs to agent 0
    assert scene.track_ids[0] == first["track_id"]
    assert tuple(scene.xy[0, first["timestep"]]) == (first["position_x"], first["position_y"])


@pytest.mark.shared
def test_real_timestamps_and_map(real):
    path, scene, table = real
    start = table["start_timestamp"][0].as_py()
    assert scene.timestamps.shape == (scene.xy.shape[1],)
    assert scene.timestamps[0] == pytest.approx(start / 1e9, abs=1e-6)
    np.testing.assert_allclose(np.diff(scene.timestamps), DT, atol=1e-6)
    assert scene.dt == DT and not scene.timing.irregular
    assert scene.map_ref == str(path.parent / f"log_map_archive_{scene.scene_id}.json")
    assert Path(scene.map_ref).is_file()


@pytest.mark.shared
def test_list_real_folder():
    files = _real_files()
    if not files:
        pytest.skip(f"no Argoverse 2 scenarios under {AV2_DIR}")
    assert list_files(AV2_DIR, ".parquet", "scenario_*") == files
    assert list_files(files[0], ".parquet", "scenario_*") == [files[0]]


# ---------------------------------------------------------------- synthetic scenarios


def _columns(steps: int = T_OBS + T_FUT, city: str = "austin") -> dict[str, list]:
    """A valid scenario: tracks "z9" (fragment), focal "f1", "AV", in that order of rows."""
    cols: dict[str, list] = {k: [] for k in ("track_id", "object_type", "object_category")}
    cols |= {"timestep": [], "position_x": [], "position_y": []}
    tracks = [("z9", "pedestrian", 0, range(10, 30)), ("f1", "vehicle", 3, range(steps))]
    tracks.append(("AV", "vehicle", 1, range(steps)))
    for k, (tid, kind, cat, ts) in enumerate(tracks):
        for t in ts:
            cols["track_id"].append(tid)
            cols["object_type"].append(kind)
            cols["object_category"].append(cat)
            cols["timestep"].append(t)
            cols["position_x"].append(100.0 * k + t)
            cols["position_y"].append(-50.0 * k + 0.5 * t)
    n = len(cols["track_id"])
    cols["observed"] = [t < T_OBS for t in cols["timestep"]]
    cols["scenario_id"] = ["s-1"] * n
    cols["city"] = [city] * n
    cols["focal_track_id"] = ["f1"] * n
    cols["start_timestamp"] = [3.15986559459579e17] * n
    cols["end_timestamp"] = [3.15986559459579e17 + 10.9e9] * n
    cols["num_timestamps"] = [110] * n
    return cols


def _bytes(cols: dict[str, list] | pa.Table) -> bytes:
    table = cols if isinstance(cols, pa.Table) else pa.table(cols)
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return sink.getvalue().to_pybytes()


def _write(folder: Path, cols: dict[str, list], sid: str = "s-1") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"scenario_{sid}.parquet"
    path.write_bytes(_bytes(cols))
    return path


def test_synthetic_scene():
    scene = parse_av2_parquet("x.parquet", _bytes(_columns()))
    assert list(scene.track_ids) == ["z9", "f1", "AV"]  # first appearance, not sorted
    assert list(scene.object_types) == ["pedestrian", "vehicle", "vehicle"]
    assert list(scene.categories) == [0, 3, 1]
    assert (scene.focal, scene.av, scene.xy.shape) == (1, 2, (3, 110, 2))
    assert scene.valid[0].sum() == 20 and not scene.valid[0, :10].any()
    assert np.isnan(scene.xy[0, :10]).all()
    assert tuple(scene.xy[2, 7]) == (207.0, -96.5)
    assert scene.timestamps[-1] - scene.timestamps[0] == pytest.approx(10.9, abs=1e-6)
    assert scene.map_ref is None


def test_test_split_and_no_av():
    cols = pa.table(_columns(steps=T_OBS))
    cols = cols.filter(pc.not_equal(cols["track_id"], "AV"))
    scene = parse_av2_parquet("x.parquet", _bytes(cols))
    assert (scene.t_obs, scene.t_fut, scene.has_future, scene.av) == (T_OBS, 0, False, -1)
    assert scene.timestamps.shape == (T_OBS,)


MAP_JSON = '{"drivable_areas": {}, "lane_segments": {}, "pedestrian_crossings": {}}'


def test_map_ref(tmp_path):
    path = _write(tmp_path / "a", _columns())
    (tmp_path / "a" / "log_map_archive_other.json").write_text(MAP_JSON)
    assert parse_av2_parquet(str(path), path.read_bytes()).map_ref.endswith("other.json")
    (tmp_path / "a" / "log_map_archive_s-1.json").write_text(MAP_JSON)
    assert parse_av2_parquet(str(path), path.read_bytes()).map_ref.endswith("_s-1.json")
    path = _write(tmp_path / "b", _columns())
    for k in "xy":
        (tmp_path / "b" / f"log_map_archive_{k}.json").write_text(MAP_JSON)
    assert parse_av2_parquet(str(path), path.read_bytes()).map_ref is None


@pytest.mark.parametrize(
    "text", ['{"drivable_areas": {', "[1, 2]", '{"lane_segments": {}}', ""], ids=str
)
def test_corrupt_map_json(tmp_path, text):
    path = _write(tmp_path, _columns())
    (tmp_path / "log_map_archive_s-1.json").write_text(text)
    with pytest.raises(DataError) as e:
        parse_av2_parquet(str(path), path.read_bytes())
    assert e.value.kind == "corrupt map JSON"
    assert "log_map_archive_s-1.json" in str(e.value) and "\n" not in str(e.value)


def test_map_edit_misses_the_cache(tmp_path):
    """A scenario's map archive is part of its cache key: a broken map is noticed on reload."""
    from mpbench.data.bulk import LoadOptions
    from mpbench.data.sources import load_source

    path = _write(tmp_path / "d", _columns())
    (path.parent / "log_map_archive_s-1.json").write_text(MAP_JSON)
    opts = LoadOptions(cache_dir=tmp_path / "cache", progress=False)
    assert load_source(f"av2:{tmp_path / 'd'}", options=opts).cache == "miss"
    (path.parent / "log_map_archive_s-1.json").write_text("{oops")
    again = load_source(f"av2:{tmp_path / 'd'}", options=opts)
    assert again.cache == "miss" and again.rejected_by_kind() == {"corrupt map JSON": 1}


def test_list_files(tmp_path):
    b = _write(tmp_path / "d" / "b", _columns(), "b")
    a = _write(tmp_path / "d" / "a" / "deep", _columns(), "a")
    (tmp_path / "d" / "other.parquet").write_bytes(b"")
    assert list_files(tmp_path / "d", ".parquet", "scenario_*") == [a, b]
    assert list_files(b, ".parquet", "scenario_*") == [b]
    with pytest.raises(DataError) as e:
        list_files(tmp_path / "missing", ".parquet", "scenario_*")
    assert e.value.kind == "not found"
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataError) as e:
        list_files(tmp_path / "empty", ".parquet", "scenario_*")
    assert e.value.kind == "no data files"


# ---------------------------------------------------------------- bad input


def _edit(**changes) -> dict[str, list]:
    """`_columns()` with some rows changed: column -> {row: value}."""
    cols = _columns()
    for col, rows in changes.items():
        for row, value in rows.items():
            cols[col][row] = value
    return cols


def _drop(cols: dict[str, list], rows) -> pa.Table:
    keep = np.ones(len(cols["track_id"]), bool)
    keep[list(rows)] = False
    return pa.table(cols).filter(pa.array(keep))


GOOD = _bytes(_columns())
FOCAL_ROW = 20  # the focal track "f1" has rows 20..129, timestep = row - 20
BAD = {
    "garbage": (b"this is not parquet at all", "corrupt parquet"),
    "empty bytes": (b"", "corrupt parquet"),
    "truncated": (GOOD[: len(GOOD) // 2], "corrupt parquet"),
    "no footer": (GOOD[:-8], "corrupt parquet"),
    "missing column": (
        _bytes(pa.table(_columns()).drop_columns(["position_y", "city"])),
        "missing columns",
    ),
    "empty table": (_bytes(pa.table(_columns()).slice(0, 0)), "empty table"),
    "two focal ids": (_bytes(_edit(focal_track_id={5: "z9"})), "mixed scenario"),
    "two cities": (_bytes(_edit(city={0: "miami"})), "mixed scenario"),
    "two scenario ids": (_bytes(_edit(scenario_id={3: "s-2"})), "mixed scenario"),
    "unknown city": (_bytes(_columns(city="palo_alto")), "unknown city"),
    "nan position": (_bytes(_edit(position_x={40: float("nan")})), "non-finite positions"),
    "inf position": (_bytes(_edit(position_y={40: float("inf")})), "non-finite positions"),
    "null position": (_bytes(_edit(position_y={40: None})), "null values"),
    "negative timestep": (_bytes(_edit(timestep={0: -1})), "bad timestep"),
    "duplicate rows": (_bytes(_edit(timestep={FOCAL_ROW + 1: 0})), "duplicate rows"),
    "wrong step count": (_bytes(_columns(steps=80)), "wrong step count"),
    "too many steps": (_bytes(_edit(timestep={FOCAL_ROW + 109: 110})), "wrong step count"),
    "focal not a track": (
        _bytes(_columns() | {"focal_track_id": ["nobody"] * 240}),
        "no focal track",
    ),
    "focal unseen at 49": (_bytes(_drop(_columns(), [FOCAL_ROW + 49])), "focal not observed"),
    "timestep as text": (
        _bytes(_columns() | {"timestep": [f"t{t}" for t in _columns()["timestep"]]}),
        "bad column type",
    ),
    "fractional timestep": (_bytes(_edit(timestep={0: 10.5})), "bad column type"),
    "category changes": (_bytes(_edit(object_category={FOCAL_ROW + 3: 2})), "inconsistent track"),
    "category out of range": (_bytes(_edit(object_category={0: 7})), "bad category"),
    "too few timestamps": (_bytes(_columns() | {"num_timestamps": [50] * 240}), "bad timestamps"),
}


def test_good_fixture_parses():
    assert parse_av2_parquet("good.parquet", GOOD).n_agents == 3


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input(case, tmp_path):
    data, kind = BAD[case]
    path = tmp_path / "scenario_bad.parquet"
    path.write_bytes(data)
    with pytest.raises(DataError) as e:
        parse_av2_parquet(str(path), path.read_bytes())
    assert (e.value.kind, e.value.path) == (kind, str(path)), str(e.value)
    assert "\n" not in str(e.value) and str(e.value).startswith(str(path))
