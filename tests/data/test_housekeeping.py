"""`mpbench cache list|prune`: stores with their source, size, scenes and last use; removal by
age and by size, least recently used first; nothing removed by a dry run or by a load."""

from __future__ import annotations

import os
import time
from datetime import UTC, datetime
from pathlib import Path

import pytest

from mpbench.cli import main
from mpbench.core.atomic import atomic_write_json
from mpbench.core.errors import MpbenchError
from mpbench.data.cache import SceneCache
from mpbench.data.housekeeping import (
    UNFINISHED_GRACE_S,
    list_stores,
    parse_age,
    prune,
    render_list,
)
from mpbench.data.store import USED, WRITER_LOCK
from tests.scenes import make_scene

DAY = 86400


def _iso(t: float) -> str:
    return datetime.fromtimestamp(t, UTC).isoformat(timespec="seconds")


@pytest.fixture
def cache(tmp_path) -> Path:
    """Three stores last used 40, 10 and 0 days ago, an old-format pack, an unfinished store,
    a manifest and a map cache."""
    c = SceneCache(tmp_path / "c")
    now = time.time()
    for key, days, n in (("old", 40, 3), ("mid", 10, 2), ("new", 0, 1)):
        path = c.save(
            key, f"test:{key}", [make_scene(2, seed=i, scene_id=str(i)) for i in range(n)]
        )
        atomic_write_json(path / USED, {"last_used": _iso(now - days * DAY)})
    pack = c.root / "scenes-abc"
    pack.mkdir()
    (pack / "xy.npy").write_bytes(b"x" * 1000)
    os.utime(pack, (now - 100 * DAY, now - 100 * DAY))
    (c.root / ".tmp-store-zzz-1").mkdir()
    (c.root / "manifests").mkdir()
    (c.root / "manifests" / "m.arrow").write_bytes(b"m")
    (c.root / "map-1.npz").write_bytes(b"map")
    return c.root


def _names(root: Path) -> list[str]:
    return sorted(p.name for p in root.iterdir())


def test_list(cache):
    stores = list_stores(cache)
    states = {s.path.name: (s.state, s.source, s.scenes) for s in stores}
    assert states == {
        "store-new": ("ok", "test:new", 1),
        "store-mid": ("ok", "test:mid", 2),
        "store-old": ("ok", "test:old", 3),
        "scenes-abc": ("old format", "-", None),
        ".tmp-store-zzz-1": ("unfinished", "-", None),
    }
    order = [s.path.name for s in stores]  # most recently used first
    assert set(order[:2]) == {"store-new", ".tmp-store-zzz-1"}
    assert order[2:] == ["store-mid", "store-old", "scenes-abc"]
    text = render_list(cache)
    assert "test:old" in text and "5 store(s)" in text and "1 manifest(s)" in text


def test_prune_older_than(cache):
    out = prune(cache, older_than="30d")
    assert "removed 2 store(s)" in out and "store-old" in out and "scenes-abc" in out
    assert _names(cache) == [".tmp-store-zzz-1", "manifests", "map-1.npz", "store-mid", "store-new"]


def test_prune_max_size_least_recently_used_first(cache):
    sizes = {s.path.name: s.bytes for s in list_stores(cache)}
    keep = sizes["store-new"] + sizes["store-mid"] + sizes[".tmp-store-zzz-1"]
    prune(cache, max_size_gb=(keep + 0.5) / 1e9)  # keep / 1e9 * 1e9 may round below keep
    assert _names(cache) == [".tmp-store-zzz-1", "manifests", "map-1.npz", "store-mid", "store-new"]
    prune(cache, max_size_gb=0)  # all but an unfinished store a parse may still be writing
    assert _names(cache) == [".tmp-store-zzz-1", "manifests", "map-1.npz"]


def test_unfinished_store_pruned_after_the_grace(cache):
    t = time.time() - UNFINISHED_GRACE_S - 10
    os.utime(cache / ".tmp-store-zzz-1", (t, t))
    prune(cache, older_than="1h")
    assert ".tmp-store-zzz-1" not in _names(cache)


def test_a_store_being_written_is_never_pruned(cache):
    """A parse's store in the making, old by its folder's time, is listed as being written by
    this pid and kept by any prune; it finishes into place."""
    writer = SceneCache(cache).writer("busy", "test:busy")
    t = time.time() - UNFINISHED_GRACE_S - 10
    os.utime(writer.tmp, (t, t))
    (info,) = [s for s in list_stores(cache) if s.path == writer.tmp]
    assert info.state == "being written" and info.writer.pid == os.getpid()
    assert f"being written (pid {os.getpid()})" in render_list(cache)
    out = prune(cache, older_than="1s", max_size_gb=0)
    assert writer.tmp.name not in out and writer.tmp.is_dir()
    writer.add(make_scene(2, seed=0, scene_id="0"))
    assert writer.finish() == SceneCache(cache).path("busy")
    assert len(SceneCache(cache).load("busy")[0]) == 1


def test_debris_is_listed_and_removed_by_every_prune(cache):
    """A store set aside to be removed (`.old-*`, left by a removal cut short) and one whose
    writer was killed (its lock file there, free) are listed and removed by any prune."""
    aside = cache / ".old-store-mid-999999"
    (cache / "store-mid").rename(aside)
    dead = cache / ".tmp-store-dead-1"
    dead.mkdir()
    (dead / WRITER_LOCK).write_text('{"pid": 999999}')
    states = {s.path.name: s.state for s in list_stores(cache)}
    assert states[aside.name] == "left over" and states[dead.name] == "abandoned"
    assert states[".tmp-store-zzz-1"] == "unfinished"  # no lock file: kept for the grace
    out = prune(cache, older_than="1000d", dry_run=True)
    assert "would remove 2 store(s)" in out and "left over, test:mid" in out
    out = prune(cache, older_than="1000d")
    assert "removed 2 store(s)" in out
    assert _names(cache) == [".tmp-store-zzz-1", "manifests", "map-1.npz", "scenes-abc",
                             "store-new", "store-old"]  # fmt: skip


def test_dry_run_removes_nothing(cache):
    before = _names(cache)
    out = prune(cache, older_than="1d", dry_run=True)
    assert out.count("would remove store-") == 2 and "would remove 3 store(s)" in out
    assert _names(cache) == before


def test_a_load_records_use_and_is_then_kept(cache):
    SceneCache(cache).load("old")
    prune(cache, older_than="30d")
    assert "store-old" in _names(cache)


def test_ages_and_bad_arguments():
    assert parse_age("30d") == parse_age("30") == 30 * DAY
    assert (parse_age("12h"), parse_age("2w"), parse_age("90m"), parse_age("1.5s")) == (
        12 * 3600,
        14 * DAY,
        5400,
        1.5,
    )
    for bad in ("", "3x", "-1d", "d"):
        with pytest.raises(MpbenchError, match="--older-than"):
            parse_age(bad)
    with pytest.raises(MpbenchError, match="give --older-than D, --max-size GB"):
        prune(Path("/nonexistent"))
    with pytest.raises(MpbenchError, match="--max-size -1"):
        prune(Path("/nonexistent"), max_size_gb=-1)


def test_cli(cache, capsys):
    assert main(["cache", "list", "--cache-dir", str(cache)]) == 0
    assert "store-old" in capsys.readouterr().out
    assert main(["cache", "prune", "--older-than", "20d", "--cache-dir", str(cache)]) == 0
    assert "removed 2 store(s)" in capsys.readouterr().out
    assert main(["cache", "prune", "--cache-dir", str(cache)]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("mpbench: error: cache prune: give")
    assert main(["cache", "list", "--cache-dir", str(cache / "none")]) == 0
    assert "no stores in" in capsys.readouterr().out
