"""The manifest: a reopen hashes only files whose stat changed; edits are parsed again, racy
files (written within a time tick of their hash) included; a file changed during a parse."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from mpbench.core.errors import DataError, MpbenchError
from mpbench.data import bulk, manifest
from mpbench.data.bulk import LoadOptions, LoadResult
from mpbench.data.manifest import RACY_WINDOW_NS, Manifest, changed_file, racy
from mpbench.data.sources import load_source
from tests.data.av1_files import av1_csv, write_files

OLD_NS = 1_600_000_000 * 10**9  #: a past mtime, well outside the racy window


@pytest.fixture
def folder(tmp_path, monkeypatch) -> Path:
    """Four CSVs with an old mtime (as a dataset downloaded long ago), loaded by a manifest
    whose clock runs ahead, as if it were later: their ctime (now: no call sets it) is then old
    enough not to be racy."""
    write_files(tmp_path / "data", {f"{i}.csv": av1_csv(seed=i) for i in range(4)})
    for f in (tmp_path / "data").iterdir():
        os.utime(f, ns=(OLD_NS, OLD_NS))
    real = manifest.clock_ns
    monkeypatch.setattr(manifest, "clock_ns", lambda: real() + 5 * RACY_WINDOW_NS)
    return tmp_path / "data"


def _load(folder: Path, cache: Path) -> LoadResult:
    return load_source(
        f"av1:{folder}", options=LoadOptions(cache_dir=cache, workers=1, progress=False)
    )


@pytest.fixture
def hashed(monkeypatch) -> list[str]:
    """The files hashed, by name, as loads go."""
    seen: list[str] = []
    real = manifest.content_digest

    def counting(path):
        seen.append(Path(path).name)
        return real(path)

    monkeypatch.setattr(manifest, "content_digest", counting)
    return seen


def test_reopen_hashes_nothing(folder, tmp_path, hashed):
    first = _load(folder, tmp_path / "c")
    assert first.cache == "miss" and sorted(hashed) == ["0.csv", "1.csv", "2.csv", "3.csv"]
    hashed.clear()
    again = _load(folder, tmp_path / "c")
    assert again.cache == "hit" and hashed == []
    assert again.content_hash == first.content_hash


def test_only_the_changed_file_is_hashed_and_parsed(folder, tmp_path, hashed, monkeypatch):
    first = _load(folder, tmp_path / "c")
    path = folder / "2.csv"
    path.write_bytes(path.read_bytes().replace(b",PIT", b",MIA"))  # same size, new contents
    os.utime(path, ns=(OLD_NS, OLD_NS))  # and the same mtime: its ctime still moved
    hashed.clear()
    again = _load(folder, tmp_path / "c")
    assert hashed == ["2.csv"]
    assert again.cache == "miss" and again.content_hash != first.content_hash
    assert [s.city for s in again.scenes] == ["PIT", "PIT", "MIA", "PIT"]


def test_touched_file_with_the_same_contents_hits(folder, tmp_path, hashed):
    first = _load(folder, tmp_path / "c")
    os.utime(folder / "1.csv", ns=(OLD_NS + 10**9, OLD_NS + 10**9))
    hashed.clear()
    again = _load(folder, tmp_path / "c")
    assert hashed == ["1.csv"] and again.cache == "hit"
    assert again.content_hash == first.content_hash


def test_coarse_clock_same_tick_edit_is_parsed_again(tmp_path, monkeypatch):
    """On a file system whose times have 1 s granularity (and no ctime), a same-size edit in the
    same second as the load keeps the stat; the entry was racy, so it is hashed again."""

    def coarse(path):
        st = os.stat(path)
        second = st.st_mtime_ns // 10**9 * 10**9
        return st.st_size, second, second, st.st_ino

    monkeypatch.setattr(manifest, "stat_of", coarse)
    write_files(tmp_path / "data", {f"{i}.csv": av1_csv(seed=i) for i in range(3)})
    path = tmp_path / "data" / "1.csv"
    before = coarse(path)
    first = _load(tmp_path / "data", tmp_path / "c")
    path.write_bytes(path.read_bytes().replace(b",PIT", b",MIA"))
    if coarse(path) != before:
        pytest.skip("the second ticked over between the write and the edit")
    again = _load(tmp_path / "data", tmp_path / "c")
    assert again.cache == "miss" and again.content_hash != first.content_hash
    assert [s.city for s in again.scenes] == ["PIT", "MIA", "PIT"]


def test_racy_rule():
    now = OLD_NS + 100 * 10**9
    stats = np.array(
        [
            [10, now - RACY_WINDOW_NS - 1, now - RACY_WINDOW_NS - 1, 1],  # old enough
            [10, now - RACY_WINDOW_NS - 1, now - 1, 1],  # ctime too recent
            [10, now, now - 10**12, 1],  # mtime too recent
            [-1, -1, -1, -1],  # no stat
        ],
        np.int64,
    )
    assert racy(stats, np.full(4, now)).tolist() == [False, True, True, True]


def test_manifest_file_round_trip_and_garbage(folder, tmp_path):
    files = sorted(folder.iterdir())
    m = Manifest(tmp_path / "c", folder)
    snap = m.snapshot(files)
    assert snap.hashed == 4
    m.save(snap)
    again = Manifest(tmp_path / "c", folder).snapshot(files)
    assert again.hashed == 0 and again.digests == snap.digests
    m.file.write_bytes(b"garbage")  # an unreadable manifest is an empty one
    assert Manifest(tmp_path / "c", folder).snapshot(files).hashed == 4


def test_relative_and_absolute_paths_share_entries(folder, tmp_path, monkeypatch):
    _load(folder, tmp_path / "c")
    monkeypatch.chdir(folder.parent)
    m = Manifest(tmp_path / "c", Path("data"))
    assert m.snapshot(sorted(Path("data").iterdir())).hashed == 0


def test_changed_file(folder, tmp_path):
    files = sorted(folder.iterdir())
    snap = Manifest(tmp_path / "c", folder).snapshot(files)
    assert changed_file(snap) is None
    files[3].write_bytes(files[3].read_bytes() + b"\n")
    assert changed_file(snap) == files[3]


def test_file_changed_during_the_parse_is_an_error(folder, tmp_path, monkeypatch):
    real = bulk.iter_outcomes

    def parse_then_edit(*args, **kwargs):
        yield from real(*args, **kwargs)
        (folder / "1.csv").write_bytes(av1_csv(seed=9))

    monkeypatch.setattr(bulk, "iter_outcomes", parse_then_edit)
    with pytest.raises(DataError) as e:
        _load(folder, tmp_path / "c")
    assert e.value.path == str(folder / "1.csv") and e.value.kind == "changed during parse"
    assert "\n" not in str(e.value) and "load again" in str(e.value)
    stores = [p for p in (tmp_path / "c").iterdir() if p.name != manifest.MANIFESTS]
    assert stores == []  # the half-written store was removed, nothing cached
    monkeypatch.setattr(bulk, "iter_outcomes", real)
    assert _load(folder, tmp_path / "c").cache == "miss"


def test_manifest_that_cannot_be_written_is_one_line(folder, tmp_path, monkeypatch):
    import errno

    def full(path, write):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(manifest, "atomic_write", full)
    m = Manifest(tmp_path / "c", folder)
    with pytest.raises(MpbenchError) as e:
        m.save(m.snapshot(sorted(folder.iterdir())))
    assert str(e.value).startswith(f"cache manifest {m.file}: ") and "No space left" in str(e.value)
    assert "\n" not in str(e.value)


def test_same_stat_edit_during_the_parse_is_an_error(tmp_path, monkeypatch):
    """A file rewritten during the parse within its time tick keeps its stat (here: a file
    system whose times never move, as with a coarse clock); it was hashed within the racy
    window, so it is hashed again after the parse, and the edit is caught."""
    frozen = manifest.clock_ns()

    def fixed_times(path):
        st = os.stat(path)
        return st.st_size, frozen, frozen, st.st_ino

    monkeypatch.setattr(manifest, "stat_of", fixed_times)
    write_files(tmp_path / "data", {f"{i}.csv": av1_csv(seed=i) for i in range(3)})
    path = tmp_path / "data" / "1.csv"
    real = bulk.iter_outcomes

    def parse_then_edit(*args, **kwargs):
        yield from real(*args, **kwargs)
        before = fixed_times(path)
        path.write_bytes(path.read_bytes().replace(b",PIT", b",MIA"))  # same size
        assert fixed_times(path) == before

    monkeypatch.setattr(bulk, "iter_outcomes", parse_then_edit)
    with pytest.raises(DataError) as e:
        _load(tmp_path / "data", tmp_path / "c")
    assert e.value.path == str(path) and e.value.kind == "changed during parse"
    assert "\n" not in str(e.value)
