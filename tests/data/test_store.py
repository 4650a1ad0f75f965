"""The on-disk store: exact round trip in Arrow IPC, readable by plain pyarrow, written in chunks,
atomic, rebuilt when truncated or of another format, and a full disk cleaned up."""

from __future__ import annotations

import errno
import json
import os
import stat

import numpy as np
import pyarrow as pa
import pytest

from mpbench.core.errors import DataError, MpbenchError
from mpbench.data import store
from mpbench.data.cache import SceneCache
from mpbench.data.store import (
    META,
    SCENES,
    STORE_FORMAT,
    USED,
    StoreWriter,
    last_used,
    open_store,
)
from tests.data.test_cache import REJECTED, assert_same, scenes  # noqa: F401  (a fixture)
from tests.scenes import make_scene


def _write(path, items, source="test:x"):
    with StoreWriter(path, source) as w:
        for item in items:
            w.add(item)
        return w.finish()


def _read(path):
    opened = open_store(path)
    assert not isinstance(opened, str), opened
    return [
        opened.chunk(i).scene(j)
        for i in range(len(opened.starts) - 1)
        for j in range(int(opened.starts[i + 1] - opened.starts[i]))
    ], opened.rejected


def test_round_trip(tmp_path, scenes):  # noqa: F811
    _write(tmp_path / "s", [*scenes, *REJECTED])
    assert_same(_read(tmp_path / "s"), (scenes, REJECTED))


def test_a_store_is_readable_as_the_umask_allows(tmp_path):
    old = os.umask(0o022)
    try:
        dest = _write(tmp_path / "s", [])
    finally:
        os.umask(old)
    assert stat.S_IMODE(dest.stat().st_mode) == 0o755
    assert {stat.S_IMODE(f.stat().st_mode) for f in dest.iterdir()} == {0o644}


def test_empty_and_rejections_only(tmp_path):
    _write(tmp_path / "a", [])
    assert_same(_read(tmp_path / "a"), ([], []))
    _write(tmp_path / "b", REJECTED)
    assert_same(_read(tmp_path / "b"), ([], REJECTED))


def test_written_in_chunks(tmp_path, monkeypatch):
    monkeypatch.setattr(store, "CHUNK_SCENES", 3)
    many = [make_scene(2 + i % 4, seed=i, scene_id=f"s{i}") for i in range(8)]
    _write(tmp_path / "s", many)
    opened = open_store(tmp_path / "s")
    assert opened.starts.tolist() == [0, 3, 6, 8]
    assert_same(_read(tmp_path / "s"), (many, []))


def test_views_are_read_only(tmp_path, scenes):  # noqa: F811
    _write(tmp_path / "s", scenes)
    scene = _read(tmp_path / "s")[0][0]
    with pytest.raises(ValueError, match="read-only"):
        scene.xy[0, 0, 0] = 1.0


def test_plain_pyarrow_reads_it(tmp_path, scenes):  # noqa: F811
    """The open format: any Arrow reader gets a row per scene, its lists the scene's arrays."""
    _write(tmp_path / "s", scenes)
    table = pa.ipc.open_file(str(tmp_path / "s" / SCENES)).read_all()
    assert table.num_rows == len(scenes)
    assert table["scene_id"].to_pylist() == [s.scene_id for s in scenes]
    row = table.slice(3, 1).to_pylist()[0]
    s = scenes[3]
    assert row["n_agents"] == s.n_agents and row["n_steps"] == s.xy.shape[1]
    np.testing.assert_array_equal(np.array(row["xy"]).reshape(s.xy.shape), s.xy)
    np.testing.assert_array_equal(np.array(row["valid"]).reshape(s.valid.shape), s.valid)
    assert row["track_id"] == s.track_ids.tolist() and row["map_ref"] == s.map_ref
    meta = json.loads((tmp_path / "s" / META).read_text())
    assert meta["format"] == STORE_FORMAT and meta["scenes"] == len(scenes)
    assert meta["source"] == "test:x"


@pytest.mark.parametrize(
    "ids", [["a", "bé", "ccc"], ["éa", "bcd", "xyz"], ["abc", "def", "ghi"], ["", "", ""]]
)
def test_unicode_ragged_and_fixed_width_ids(tmp_path, ids):
    s = make_scene(3, scene_id="é")
    s.track_ids = np.array(ids)
    _write(tmp_path / "s", [s])
    got = _read(tmp_path / "s")[0][0].track_ids
    assert got.tolist() == ids and got.dtype.kind == "U"


@pytest.mark.parametrize(
    ("spoil", "why"),
    [
        (lambda p: (p / SCENES).write_bytes((p / SCENES).read_bytes()[:-100]), "truncated"),
        (lambda p: (p / META).unlink(), "unfinished"),
        (lambda p: (p / META).write_text("{"), "unreadable"),
        (
            lambda p: (p / META).write_text(
                json.dumps({**json.loads((p / META).read_text()), "format": 1})
            ),
            f"of format 1, this mpbench reads format {STORE_FORMAT}",
        ),
    ],
)
def test_unusable_store_is_rebuilt_with_one_line(tmp_path, scenes, spoil, why, capsys):  # noqa: F811
    cache = SceneCache(tmp_path / "c")
    path = cache.save("k", "test:x", scenes)
    spoil(path)
    assert cache.load("k") is None
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith(f"mpbench: cache store {path} is ") and why in line
    assert line.endswith(": rebuilt")


def _full(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


def _fills_at_open(monkeypatch):
    monkeypatch.setattr(store.pa, "OSFile", _full)  # the store's first file cannot be created


def _fills_at_second_chunk(monkeypatch):
    monkeypatch.setattr(store, "CHUNK_SCENES", 2)
    calls = []
    real = store.encode

    def fills_up(chunk):
        calls.append(len(chunk))
        if len(calls) == 2:  # the first chunk is on disk, the second finds it full
            _full()
        return real(chunk)

    monkeypatch.setattr(store, "encode", fills_up)


def _fills_at_store_json(monkeypatch):
    monkeypatch.setattr(store, "atomic_write_json", _full)  # every scene written, then full


@pytest.mark.parametrize("fill", [_fills_at_open, _fills_at_second_chunk, _fills_at_store_json])
def test_disk_full_removes_the_half_written_store(tmp_path, scenes, monkeypatch, fill):  # noqa: F811
    fill(monkeypatch)
    cache = SceneCache(tmp_path / "c")
    with pytest.raises(MpbenchError) as e:
        cache.save("k", "test:x", scenes)
    msg = str(e.value)
    assert "\n" not in msg and str(cache.path("k")) in msg and "No space left" in msg
    assert "removed" in msg
    assert list((tmp_path / "c").iterdir()) == []  # no half store, no temporary folder


def test_an_error_while_parsing_leaves_nothing(tmp_path, scenes):  # noqa: F811
    cache = SceneCache(tmp_path / "c")

    def outcomes():
        yield from scenes[:2]
        raise DataError("x.csv", "empty file")

    with pytest.raises(DataError):
        cache.save("k", "test:x", outcomes())
    assert list((tmp_path / "c").iterdir()) == []


def test_open_records_last_use(tmp_path, scenes):  # noqa: F811
    cache = SceneCache(tmp_path / "c")
    path = cache.save("k", "test:x", scenes)
    assert last_used(path) is None and not (path / USED).exists()
    cache.load("k")
    assert last_used(path) is not None
    cache.load("k")  # rewritten atomically: nothing beside it
    assert sorted(p.name for p in path.iterdir()) == sorted([SCENES, store.REJECTED, META, USED])
