"""Argoverse 1 CSV parser on broken files, and the batched parser against the one-file one."""

from __future__ import annotations

import random

import pytest

from mpbench.core.errors import DataError
from mpbench.core.scene import Scene
from mpbench.data import av1
from mpbench.data.av1 import T_OBS, parse_av1_csv
from tests.data.av1_files import AGENT_ID, HEADER, Row, av1_csv, av1_rows, render
from tests.scenes import assert_same_scene

NAME = "some/dir/data/123.csv"


def parse(data: bytes, name: str = NAME) -> Scene:
    return parse_av1_csv(name, data)


def _rows_of(rows: list[Row], track: str) -> list[Row]:
    return [r for r in rows if r[1] == track]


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
    assert reason(_edit(_unknown_type)) == "unknown OBJECT_TYPE 'CAR'"  # not np.str_(...)


def _both(first, second):
    def fn(rows):
        first(rows)
        second(rows)

    return fn


#: (case id, a file with two faults, the kind of the one checked first): the order of the checks
#: in `av1._scene`, which issue 31's split of it into steps kept.
FIRST_FAULT = [
    (
        "mixed cities + inf TIMESTAMP",
        _both(_mixed_cities, _replace_agent_value(3, 0, "inf")),
        "mixed cities",
    ),
    (
        "NaN X + unknown city",
        _both(_replace_agent_value(3, 3, "nan"), _unknown_city),
        "unknown city",
    ),
    ("19 timestamps + duplicate row", _both(_drop_steps(19), _duplicate_row), "too few timestamps"),
    ("unknown type + duplicate row", _both(_unknown_type, _duplicate_row), "duplicate rows"),
    ("type changes + unknown type", _both(_changing_type, _unknown_type), "unknown object type"),
    (
        "two AVs + AGENT missing",
        _both(_two_avs, _agent_unobserved_at_last_step),
        "several AV tracks",
    ),
]


@pytest.mark.parametrize(
    ("edit", "kind"), [(e, k) for _, e, k in FIRST_FAULT], ids=[c for c, _, _ in FIRST_FAULT]
)
def test_the_first_check_names_a_file_with_two_faults(edit, kind):
    with pytest.raises(DataError) as info:
        parse(_edit(edit))
    _check_error(info.value, NAME, kind)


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
        assert_same_scene(got, want)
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
    parse_batch = av1.parse_av1_batch
    items = _good_items()
    out = parse_batch(items)
    assert len(out) == len(items)
    for (name, data), got in zip(items, out, strict=True):
        _assert_same_result(got, parse_av1_csv(name, data))


def test_batch_of_good_and_bad_files_equals_single_parses():
    """Bad files that still read as CSV (no AGENT, mixed cities...) and ones that do not."""
    parse_batch = av1.parse_av1_batch
    items = _good_items()
    items += [(f"bad/{i}-{case}.csv", data) for i, (case, data, _) in enumerate(BAD)]
    random.Random(0).shuffle(items)
    out = parse_batch(items)
    assert len(out) == len(items)
    for (name, data), got in zip(items, out, strict=True):
        _assert_same_result(got, _single(name, data))


@pytest.mark.parametrize(("data", "kind"), [(d, k) for _, d, k in BAD], ids=[c for c, _, _ in BAD])
def test_batch_bad_file_among_good_ones(data, kind):
    parse_batch = av1.parse_av1_batch
    good = _good_items()[:3]
    items = [good[0], ("x/bad.csv", data), *good[1:]]
    out = parse_batch(items)
    assert isinstance(out[1], DataError)
    _check_error(out[1], "x/bad.csv", kind)
    for (name, d), got in zip(items, out, strict=True):
        _assert_same_result(got, _single(name, d))


def test_batch_of_csv_clean_bad_files_only():
    """Only semantic errors: the one-call path must still name each file and its kind."""
    parse_batch = av1.parse_av1_batch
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
    parse_batch = av1.parse_av1_batch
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
    assert av1.parse_av1_batch([]) == []
