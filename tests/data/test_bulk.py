"""Bulk loads: folders and archives of generated Argoverse 1 CSVs, good and broken mixed."""

from __future__ import annotations

import re
from collections import Counter
from pathlib import Path

import pytest

from mpbench.core.errors import DataError, MpbenchError
from mpbench.core.scene import Scene
from mpbench.core.workers import process_pool
from mpbench.data import bulk
from mpbench.data.av1 import parse_av1_batch, parse_av1_csv
from mpbench.data.bulk import BATCH, LoadOptions, LoadResult, load_files, per_file
from mpbench.data.sources import load_source
from tests.data.av1_files import av1_csv, av1_rows, render, write_files, write_tar
from tests.scenes import assert_same_scenes

OPTS = LoadOptions(cache=False, workers=1, progress=False)


def _no_agent() -> bytes:
    rows = av1_rows(seed=7)
    return render([[r[0], r[1], "OTHERS" if r[2] == "AGENT" else r[2], *r[3:]] for r in rows])


def _non_numeric_x() -> bytes:
    rows = av1_rows(seed=8)
    rows[5][3] = "12.5m"
    return render(rows)


#: Broken files (name -> (bytes, the kind they are rejected as)), in path order among the good.
BROKEN = {
    "04.csv": (b"", "empty file"),
    "105.csv": (_no_agent(), "no AGENT track"),
    "25.csv": (_non_numeric_x(), "non-numeric value"),
}
GOOD = {
    "10.csv": {},
    "11.csv": {"city": "MIA"},
    "12.csv": {"n_steps": 20},
    "2.csv": {},
    "3.csv": {},
}
GOOD_IDS = ["10", "11", "12", "2", "3"]  # sorted by path, as strings


def _contents() -> dict[str, bytes]:
    files = {name: data for name, (data, _) in BROKEN.items()}
    files |= {name: av1_csv(seed=i, **kw) for i, (name, kw) in enumerate(GOOD.items())}
    return dict(sorted(files.items()))


@pytest.fixture(scope="module")
def contents() -> dict[str, bytes]:
    return _contents()


@pytest.fixture
def mixed(tmp_path, contents) -> Path:
    """A folder of five good and three broken CSVs."""
    write_files(tmp_path / "data", contents)
    return tmp_path / "data"


def _load(path: Path, parse=parse_av1_batch, opts: LoadOptions = OPTS) -> LoadResult:
    return load_files(f"av1:{path}", "av1", path, ".csv", parse, opts)


def _ids(result: LoadResult) -> list[str]:
    return [s.scene_id for s in result.scenes]


# ---------------------------------------------------------------- a folder


def test_folder_skips_and_counts(mixed):
    result = _load(mixed)
    assert _ids(result) == GOOD_IDS
    assert result.n_files == 8 and len(result.rejected) == 3
    assert result.rejected_by_kind() == Counter(kind for _, kind in BROKEN.values())
    assert [e.path for e in result.rejected] == [str(mixed / n) for n in BROKEN]
    assert [e.kind for e in result.rejected] == [kind for _, kind in BROKEN.values()]
    assert result.cache == "off" and result.spec == f"av1:{mixed}"
    assert [s.t_fut for s in result.scenes] == [30, 30, 0, 30, 30]
    assert [s.city for s in result.scenes] == ["PIT", "MIA", "PIT", "PIT", "PIT"]


def test_folder_scenes_equal_one_by_one(mixed, contents):
    expected = [parse_av1_csv(str(mixed / n), contents[n]) for n in GOOD]
    assert_same_scenes(_load(mixed).scenes, sorted(expected, key=lambda s: s.scene_id))


def test_load_source_equals_load_files(mixed):
    via_source = load_source(f"av1:{mixed}", options=OPTS)
    direct = _load(mixed)
    assert_same_scenes(via_source.scenes, direct.scenes)
    assert via_source.rejected_by_kind() == direct.rejected_by_kind()


def test_strict_raises_first_bad_file(mixed):
    with pytest.raises(DataError) as e:
        _load(mixed, opts=LoadOptions(strict=True, cache=False, workers=1, progress=False))
    assert (e.value.path, e.value.kind) == (str(mixed / "04.csv"), "empty file")


def test_single_file(mixed):
    result = _load(mixed / "2.csv")
    assert _ids(result) == ["2"] and result.rejected == []


# ---------------------------------------------------------------- parallel


def _dies_on_the_second_batch(items):
    """A batch parser whose process dies (as on a segfault) on a batch holding file 060."""
    import os

    if any(name.endswith("060.csv") for name, _ in items):
        os._exit(3)
    return parse_av1_batch(items)


def test_a_parser_process_that_dies_is_one_line_naming_its_files(tmp_path):
    files = {f"{i:03d}.csv": av1_csv(seed=i % 7) for i in range(2 * BATCH + 7)}
    write_files(tmp_path, files)
    opts = LoadOptions(cache=False, workers=2, progress=False)
    with pytest.raises(MpbenchError) as e:
        _load(tmp_path, parse=_dies_on_the_second_batch, opts=opts)
    msg = str(e.value)  # the batches in flight: the one that died (files 048-095) among them
    assert msg.startswith("a parser process died on one of the ") and "\n" not in msg
    first, last = (
        int(n) for n in re.search(r"files from .*/(\d+)\.csv to .*/(\d+)\.csv", msg).groups()
    )
    assert first <= BATCH and last >= 2 * BATCH - 1
    assert msg.endswith("(and the run stopped): parse again with --workers 1 to see the error")


def test_workers_2_equals_workers_1(tmp_path, monkeypatch):
    pools = []

    def pool(*args, **kwargs):
        pools.append(args)
        return process_pool(*args, **kwargs)

    monkeypatch.setattr(bulk, "process_pool", pool)
    n = 2 * BATCH + 7  # three batches, the last one short: sent to worker processes
    files = {f"{i:03d}.csv": av1_csv(seed=i % 7, n_steps=50 if i % 5 else 20) for i in range(n)}
    files["050.csv"] = b""
    write_files(tmp_path, files)
    serial = _load(tmp_path)
    parallel = _load(tmp_path, opts=LoadOptions(cache=False, workers=2, progress=False))
    assert pools == [(2,)]  # the parallel load did use worker processes
    assert len(serial.scenes) == n - 1
    assert_same_scenes(parallel.scenes, serial.scenes)
    assert [(e.path, e.kind) for e in parallel.rejected] == [
        (str(tmp_path / "050.csv"), "empty file")
    ]
    assert [(e.path, e.kind) for e in serial.rejected] == [
        (e.path, e.kind) for e in parallel.rejected
    ]


# ---------------------------------------------------------------- archives


@pytest.mark.parametrize("ext", [".tar.gz", ".tar.xz"])
def test_archive_equals_folder(tmp_path, mixed, contents, ext):
    members = [(f"av1-sample/data/{name}", data) for name, data in contents.items()]
    archive = write_tar(tmp_path / f"sample{ext}", [("av1-sample/", None), *members])
    from_archive = _load(archive)
    folder = _load(mixed)
    assert_same_scenes(from_archive.scenes, folder.scenes)
    assert _ids(from_archive) == GOOD_IDS  # scene ids are the members' stems
    assert from_archive.rejected_by_kind() == folder.rejected_by_kind()
    for e, name in zip(from_archive.rejected, BROKEN, strict=True):
        assert e.path.startswith(f"sample{ext}") and e.path.endswith(f"av1-sample/data/{name}")


def test_archive_root_members_scene_ids(tmp_path, contents):
    archive = write_tar(tmp_path / "sample.tar.gz", list(contents.items()))
    assert _ids(_load(archive)) == GOOD_IDS  # not prefixed with the archive's name


def test_archive_strict(tmp_path, contents):
    archive = write_tar(tmp_path / "s.tar.xz", [(f"d/{n}", b) for n, b in contents.items()])
    with pytest.raises(DataError) as e:
        _load(archive, opts=LoadOptions(strict=True, cache=False, workers=1, progress=False))
    assert e.value.kind == "empty file"
    assert e.value.path.startswith("s.tar.xz") and e.value.path.endswith("d/04.csv")


def test_archive_without_data_files(tmp_path):
    archive = write_tar(tmp_path / "e.tar.gz", [("d/", None), ("d/readme.txt", b"no data")])
    with pytest.raises(DataError) as e:
        _load(archive)
    assert (e.value.kind, e.value.path) == ("no data files", str(archive))


def test_missing_archive(tmp_path):
    with pytest.raises(DataError) as e:
        _load(tmp_path / "missing.tar.xz")
    assert (e.value.kind, e.value.path) == ("not found", str(tmp_path / "missing.tar.xz"))


# ---------------------------------------------------------------- parser failures


def flaky_batch(items: list[tuple[str, bytes]]) -> list[Scene | DataError]:
    """A batch parser with a bug: any batch of more than one file raises, as does 3.csv."""
    if len(items) > 1:
        raise RuntimeError("batch parser bug")
    if items[0][0].endswith("/3.csv"):
        raise KeyError("3")
    return parse_av1_batch(items)


def buggy_file(name: str, data: bytes) -> Scene:
    """A one-file parser that raises an unexpected exception on 2.csv."""
    if name.endswith("/2.csv"):
        raise ZeroDivisionError("division by zero in the parser")
    return parse_av1_csv(name, data)


def test_failing_batch_retried_per_file(mixed):
    result = _load(mixed, flaky_batch)
    assert _ids(result) == GOOD_IDS[:-1]
    assert_same_scenes(result.scenes, _load(mixed).scenes[:-1])
    assert result.rejected_by_kind() == Counter(
        {"empty file": 1, "no AGENT track": 1, "non-numeric value": 1, "parser error": 1}
    )
    (error,) = (e for e in result.rejected if e.kind == "parser error")
    assert error.path == str(mixed / "3.csv") and "KeyError" in error.reason


def test_parser_exception_is_a_parser_error(mixed):
    result = _load(mixed, per_file(buggy_file))
    assert _ids(result) == ["10", "11", "12", "3"]
    (error,) = (e for e in result.rejected if e.kind == "parser error")
    assert error.path == str(mixed / "2.csv")
    assert str(error) == (
        f"{mixed / '2.csv'}: parser error: ZeroDivisionError: division by zero in the parser"
    )
    assert result.n_files == 8


def test_parser_exception_fatal_when_strict(tmp_path, contents):
    write_files(tmp_path, {n: contents[n] for n in GOOD})
    with pytest.raises(DataError) as e:
        _load(tmp_path, per_file(buggy_file), LoadOptions(strict=True, cache=False, workers=1))
    assert (e.value.path, e.value.kind) == (str(tmp_path / "2.csv"), "parser error")


# ---------------------------------------------------------------- unreadable files


@pytest.fixture
def vanishing(mixed, monkeypatch) -> Path:
    """`mixed`, with 11.csv deleted after it is listed (root reads any file despite chmod 000)."""
    real = bulk.list_names

    def list_then_delete(path, suffix, pattern="*"):
        files = real(path, suffix, pattern)
        (mixed / "11.csv").unlink()
        return files

    monkeypatch.setattr(bulk, "list_names", list_then_delete)
    return mixed


def test_unreadable_counted(vanishing):
    result = _load(vanishing)
    assert _ids(result) == ["10", "12", "2", "3"]
    (error,) = (e for e in result.rejected if e.kind == "unreadable")
    assert error.path == str(vanishing / "11.csv") and "cannot read" in error.reason
    assert result.rejected_by_kind()["unreadable"] == 1 and result.n_files == 8


def test_unreadable_counted_with_cache(vanishing, tmp_path):
    opts = LoadOptions(cache_dir=tmp_path / "cache", workers=1, progress=False)
    result = _load(vanishing, opts=opts)
    assert result.cache == "miss" and _ids(result) == ["10", "12", "2", "3"]
    assert result.rejected_by_kind()["unreadable"] == 1


def test_unreadable_fatal_when_strict(vanishing):
    for name in BROKEN:
        (vanishing / name).unlink()
    with pytest.raises(DataError) as e:
        _load(vanishing, opts=LoadOptions(strict=True, cache=False, workers=1, progress=False))
    assert (e.value.path, e.value.kind) == (str(vanishing / "11.csv"), "unreadable")
