"""Argoverse 1 CSV parser: files built in code (good and broken), and real files from ../shared."""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest

from mpbench.data import av1
from mpbench.data.av1 import DT, T_FUT, T_OBS, parse_av1_csv
from mpbench.errors import DataError
from mpbench.scene import NO_CATEGORY, Scene
from tests.data.av1_files import AGENT_ID, AV_ID, HEADER, OTHERS, Row, av1_csv, av1_rows, render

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


def _assert_same_scene(a: Scene, b: Scene, *, same_order: bool = True) -> None:
    """Equal scenes; with `same_order` False, equal up to the order of the tracks."""
    assert (a.source, a.scene_id, a.city, a.t_obs, a.dt) == (
        b.source,
        b.scene_id,
        b.city,
        b.t_obs,
        b.dt,
    )
    np.testing.assert_array_equal(a.timestamps, b.timestamps)
    assert a.timing == b.timing
    if same_order:
        perm = np.arange(b.n_agents)
    else:
        assert sorted(a.track_ids) == sorted(b.track_ids)
        perm = np.array([int(np.flatnonzero(b.track_ids == t)[0]) for t in a.track_ids])
    np.testing.assert_array_equal(a.track_ids, b.track_ids[perm])
    np.testing.assert_array_equal(a.object_types, b.object_types[perm])
    np.testing.assert_array_equal(a.categories, b.categories[perm])
    np.testing.assert_array_equal(a.valid, b.valid[perm])
    np.testing.assert_array_equal(a.xy, b.xy[perm])  # NaN == NaN here
    assert a.xy.dtype == b.xy.dtype == np.float64
    assert a.track_ids[a.focal] == b.track_ids[b.focal]
    assert (a.av == -1) == (b.av == -1)
    if a.av >= 0:
        assert a.track_ids[a.av] == b.track_ids[b.av]


@pytest.mark.parametrize("seed", range(3))
def test_shuffled_rows_give_the_same_scene(seed):
    rows = av1_rows(seed=seed)
    shuffled = rows[:]
    random.Random(seed).shuffle(shuffled)
    assert shuffled != rows
    _assert_same_scene(parse(render(rows)), parse(render(shuffled)), same_order=False)


def test_crlf_and_no_trailing_newline():
    rows = av1_rows()
    ref = parse(render(rows))
    _assert_same_scene(ref, parse(render(rows, newline="\r\n")))
    _assert_same_scene(ref, parse(render(rows).rstrip(b"\n")))


def test_columns_in_another_order():
    rows = av1_rows()
    order = [5, 3, 1, 0, 4, 2]
    header = ",".join(HEADER.split(",")[i] for i in order)
    permuted = [[r[i] for i in order] for r in rows]
    _assert_same_scene(parse(render(rows)), parse(render(permuted, header)))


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


# ---------------------------------------------------------------- bad input


def _edit(fn) -> bytes:
    """A file from the valid rows after `fn(rows)` edits them in place."""
    rows = av1_rows()
    fn(rows)
    return render(rows)


def _set(rows: list[Row], pred, col: int, value: str, count: int | None = None) -> None:
    hits = [r for r in rows if pred(r)]
    for r in hits[:count]:
        r[col] = value


def _drop_column(col: str) -> bytes:
    i = HEADER.split(",").index(col)
    header = ",".join(c for c in HEADER.split(",") if c != col)
    return render([r[:i] + r[i + 1 :] for r in av1_rows()], header)


def _replace_agent_value(step: int, col: int, value: str):
    def fn(rows):
        _rows_of(rows, AGENT_ID)[step][col] = value

    return fn


def _two_agents(rows):
    _set(rows, lambda r: r[1] == "00000000-0000-0000-0000-000000001001", 2, "AGENT")


def _no_agent(rows):
    _set(rows, lambda r: r[2] == "AGENT", 2, "OTHERS")


def _two_avs(rows):
    _set(rows, lambda r: r[1] == "00000000-0000-0000-0000-000000001002", 2, "AV")


def _drop_steps(keep: int):
    def fn(rows):
        ts = sorted({r[0] for r in rows}, key=float)[:keep]
        rows[:] = [r for r in rows if r[0] in ts]

    return fn


def _mixed_cities(rows):
    rows[-1][5] = "MIA"


def _unknown_city(rows):
    _set(rows, lambda r: True, 5, "NYC")


def _unknown_type(rows):
    _set(rows, lambda r: r[1] == "00000000-0000-0000-0000-000000001004", 2, "CAR")


def _changing_type(rows):
    _set(rows, lambda r: r[1] == "00000000-0000-0000-0000-000000001001", 2, "AV", count=1)


def _duplicate_row(rows):
    rows.insert(40, list(rows[39]))


def _duplicate_track_timestamp(rows):
    r = list(_rows_of(rows, AGENT_ID)[10])
    r[3] = repr(float(r[3]) + 0.5)  # another position, the same (track, timestamp)
    rows.append(r)


def _agent_unobserved_at_last_step(rows):
    last_obs = _rows_of(rows, AGENT_ID)[T_OBS - 1]
    rows.remove(last_obs)


def _short_row(rows):
    rows[7] = rows[7][:4]


#: (case id, file bytes, the DataError kind parse_av1_csv raises)
BAD = [
    ("empty", b"", "empty file"),
    ("whitespace", b"  \n\t\r\n  \n", "empty file"),
    ("header only", (HEADER + "\n").encode(), "empty file"),
    ("header only crlf", (HEADER + "\r\n").encode(), "empty file"),
    ("missing column", _drop_column("CITY_NAME"), "missing columns"),
    ("missing column Y", _drop_column("Y"), "missing columns"),
    ("no header", render(av1_rows())[len(HEADER) + 1 :], "missing columns"),
    ("non-numeric X", _edit(_replace_agent_value(3, 3, "abc")), "non-numeric value"),
    ("non-numeric TIMESTAMP", _edit(_replace_agent_value(3, 0, "t0")), "non-numeric value"),
    ("empty X", _edit(_replace_agent_value(3, 3, "")), "missing value"),
    ("empty Y", _edit(_replace_agent_value(3, 4, "")), "missing value"),
    ("empty TIMESTAMP", _edit(_replace_agent_value(3, 0, "")), "missing value"),
    ("short row", _edit(_short_row), "malformed CSV"),
    ("no AGENT", _edit(_no_agent), "no AGENT track"),
    ("two AGENTs", _edit(_two_agents), "several AGENT tracks"),
    ("two AVs", _edit(_two_avs), "several AV tracks"),
    ("19 timestamps", _edit(_drop_steps(19)), "too few timestamps"),
    ("1 timestamp", _edit(_drop_steps(1)), "too few timestamps"),
    ("35 timestamps", _edit(_drop_steps(35)), "unexpected step count"),
    ("51 timestamps", render(av1_rows(n_steps=51)), "unexpected step count"),
    ("header only, no newline", HEADER.encode(), "empty file"),
    ("NaN X", _edit(_replace_agent_value(3, 3, "nan")), "non-finite position"),
    ("NaN Y", _edit(_replace_agent_value(3, 4, "NaN")), "non-finite position"),
    ("inf X", _edit(_replace_agent_value(3, 3, "inf")), "non-finite position"),
    ("-inf Y", _edit(_replace_agent_value(3, 4, "-inf")), "non-finite position"),
    ("inf TIMESTAMP", _edit(_replace_agent_value(3, 0, "inf")), "non-finite timestamp"),
    ("mixed cities", _edit(_mixed_cities), "mixed cities"),
    ("unknown city", _edit(_unknown_city), "unknown city"),
    ("unknown object type", _edit(_unknown_type), "unknown object type"),
    ("track changes type", _edit(_changing_type), "inconsistent object type"),
    ("duplicate row", _edit(_duplicate_row), "duplicate rows"),
    ("duplicate track+timestamp", _edit(_duplicate_track_timestamp), "duplicate rows"),
    ("AGENT missing at step 20", _edit(_agent_unobserved_at_last_step), "focal agent unobserved"),
]


def _check_error(err: DataError, name: str, kind: str) -> None:
    assert err.kind == kind, f"kind {err.kind!r}, reason {err.reason!r}"
    assert err.path == name
    msg = str(err)
    assert msg.startswith(f"{name}: ") and "\n" not in msg and "\r" not in msg
    assert len(msg) > len(name) + 2


@pytest.mark.parametrize(("data", "kind"), [(d, k) for _, d, k in BAD], ids=[c for c, _, _ in BAD])
def test_bad_input(data, kind):
    with pytest.raises(DataError) as info:
        parse(data)
    _check_error(info.value, NAME, kind)


def test_nan_coordinate_is_rejected():
    """Whatever its kind, a NaN coordinate never makes it into a Scene."""
    for col in (3, 4):
        with pytest.raises(DataError) as info:
            parse(_edit(_replace_agent_value(3, col, "nan")))
        _check_error(info.value, NAME, info.value.kind)


def test_bad_input_reasons_name_the_problem():
    def reason(data: bytes) -> str:
        with pytest.raises(DataError) as info:
            parse(data)
        return info.value.reason

    assert "X" in reason(_edit(_replace_agent_value(3, 3, "abc")))
    assert "abc" in reason(_edit(_replace_agent_value(3, 3, "abc")))
    assert "CITY_NAME" in reason(_drop_column("CITY_NAME"))
    assert "19" in reason(_edit(_drop_steps(19)))
    assert "35" in reason(_edit(_drop_steps(35)))
    assert "MIA" in reason(_edit(_mixed_cities)) and "PIT" in reason(_edit(_mixed_cities))
    assert "NYC" in reason(_edit(_unknown_city))
    assert "CAR" in reason(_edit(_unknown_type))


def test_data_error_pickles():
    import pickle

    with pytest.raises(DataError) as info:
        parse(_edit(_no_agent))
    err = pickle.loads(pickle.dumps(info.value))
    assert (err.path, err.kind, err.reason, str(err)) == (
        info.value.path,
        info.value.kind,
        info.value.reason,
        str(info.value),
    )


# ---------------------------------------------------------------- batched parser


def _batch():
    fn = getattr(av1, "parse_av1_batch", None)
    if fn is None:
        pytest.skip("mpbench.data.av1.parse_av1_batch does not exist yet")
    return fn


def _assert_same_result(got, want) -> None:
    if isinstance(want, DataError):
        assert isinstance(got, DataError), f"expected DataError {want.kind!r}, got {got!r}"
        assert (got.path, got.kind, got.reason, str(got)) == (
            want.path,
            want.kind,
            want.reason,
            str(want),
        )
    else:
        assert isinstance(got, Scene), f"expected a Scene, got {got!r}"
        _assert_same_scene(got, want)
        assert (got.focal, got.av) == (want.focal, want.av)


def _single(name: str, data: bytes) -> Scene | DataError:
    try:
        return parse_av1_csv(name, data)
    except DataError as e:
        return e


def _good_items() -> list[tuple[str, bytes]]:
    rows = av1_rows(seed=5)
    shuffled = rows[:]
    random.Random(1).shuffle(shuffled)
    return [
        ("a/1.csv", av1_csv(seed=1)),
        ("a/2.csv", av1_csv(seed=2, city="MIA")),
        ("a/3.csv", av1_csv(n_steps=20, seed=3)),
        ("a/4.csv", av1_csv(seed=4, gap_after=10)),
        ("a/5.csv", render(shuffled)),
        ("a/6.csv", render(rows, newline="\r\n")),
        ("a/7.csv", render(rows).rstrip(b"\n")),
        (
            "a/8.csv",
            render(
                [[r[i] for i in (5, 3, 1, 0, 4, 2)] for r in rows],
                "CITY_NAME,X,TRACK_ID,TIMESTAMP,Y,OBJECT_TYPE",
            ),
        ),
        ("a/9.csv", render([r for r in av1_rows(seed=9) if r[2] != "AV"])),
    ]


def test_batch_of_good_files_equals_single_parses():
    parse_batch = _batch()
    items = _good_items()
    out = parse_batch(items)
    assert len(out) == len(items)
    for (name, data), got in zip(items, out, strict=True):
        _assert_same_result(got, parse_av1_csv(name, data))


def test_batch_of_good_and_bad_files_equals_single_parses():
    """Bad files that still read as CSV (no AGENT, mixed cities...) and ones that do not."""
    parse_batch = _batch()
    items = _good_items()
    items += [(f"bad/{i}-{case}.csv", data) for i, (case, data, _) in enumerate(BAD)]
    random.Random(0).shuffle(items)
    out = parse_batch(items)
    assert len(out) == len(items)
    for (name, data), got in zip(items, out, strict=True):
        _assert_same_result(got, _single(name, data))


@pytest.mark.parametrize(("data", "kind"), [(d, k) for _, d, k in BAD], ids=[c for c, _, _ in BAD])
def test_batch_bad_file_among_good_ones(data, kind):
    parse_batch = _batch()
    good = _good_items()[:3]
    items = [good[0], ("x/bad.csv", data), *good[1:]]
    out = parse_batch(items)
    assert isinstance(out[1], DataError)
    _check_error(out[1], "x/bad.csv", kind)
    for (name, d), got in zip(items, out, strict=True):
        _assert_same_result(got, _single(name, d))


def test_batch_of_csv_clean_bad_files_only():
    """Only semantic errors: the one-call path must still name each file and its kind."""
    parse_batch = _batch()
    cases = [
        c
        for c in BAD
        if c[2]
        not in {
            "empty file",
            "missing columns",
            "non-numeric value",
            "missing value",
            "malformed CSV",
        }
    ]
    items = [(f"b/{i}.csv", data) for i, (_, data, _) in enumerate(cases)]
    out = parse_batch(items)
    for (name, _), (_, _, kind), got in zip(items, cases, out, strict=True):
        assert isinstance(got, DataError)
        _check_error(got, name, kind)


def test_batch_parses_clean_files_in_one_call(monkeypatch):
    """Files in the standard layout, good or semantically bad, never fall back to one by one."""
    parse_batch = _batch()
    calls = []
    single = av1.parse_av1_csv
    monkeypatch.setattr(av1, "parse_av1_csv", lambda n, d: calls.append(n) or single(n, d))
    items = [
        ("c/1.csv", av1_csv(seed=1)),
        ("c/2.csv", av1_csv(n_steps=20, seed=2, city="MIA")),
        ("c/3.csv", _edit(_no_agent)),
        ("c/4.csv", _edit(_mixed_cities)),
        ("c/5.csv", av1_csv(seed=3)),
    ]
    out = parse_batch(items)
    assert calls == []
    assert [type(o).__name__ for o in out] == ["Scene", "Scene", "DataError", "DataError", "Scene"]
    for (name, data), got in zip(items, out, strict=True):
        _assert_same_result(got, _single(name, data))


def test_batch_empty_list():
    assert _batch()([]) == []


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
    parse_batch = _batch()
    paths = [_real_path(seq) for seq in sorted(REAL)]
    items = [(str(p), p.read_bytes()) for p in paths]
    out = parse_batch(items)
    for (name, data), got in zip(items, out, strict=True):
        _assert_same_result(got, parse_av1_csv(name, data))
