"""The scene cache: stores by key, hits and misses by content, rebuilt when unusable, and where
it lives."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from mpbench.core.cache_keys import cache_key, default_cache_dir
from mpbench.core.errors import DataError
from mpbench.core.scene import Scene
from mpbench.data import bulk
from mpbench.data.av1 import parse_av1_csv
from mpbench.data.av2 import T_FUT, T_OBS, parse_av2_parquet
from mpbench.data.bulk import LoadOptions, LoadResult
from mpbench.data.cache import SceneCache
from mpbench.data.manifest import MANIFESTS
from mpbench.data.sources import load_source
from mpbench.data.store import META, STORE_FORMAT
from tests.data.av1_files import av1_csv, write_files, write_tar
from tests.scenes import assert_same_scenes


def av2_parquet(steps: int = T_OBS + T_FUT, sid: str = "s-1") -> bytes:
    """A small valid Argoverse 2 scenario: a pedestrian fragment, the focal "f1" and "AV"."""
    tracks = [("z9", "pedestrian", 0, range(10, 30)), ("f1", "vehicle", 3, range(steps))]
    tracks.append(("AV", "vehicle", 1, range(steps)))
    rows = [
        (tid, kind, cat, t, 100.0 * k + t + 0.125, -50.0 * k + 0.5 * t)
        for k, (tid, kind, cat, ts) in enumerate(tracks)
        for t in ts
    ]
    names = ("track_id", "object_type", "object_category", "timestep", "position_x", "position_y")
    cols = {name: [r[i] for r in rows] for i, name in enumerate(names)}
    n = len(rows)
    cols |= {
        "scenario_id": [sid] * n,
        "city": ["austin"] * n,
        "focal_track_id": ["f1"] * n,
        "start_timestamp": [3.15986559459579e17] * n,
        "end_timestamp": [3.15986559459579e17 + 10.9e9] * n,
        "num_timestamps": [110] * n,
    }
    sink = pa.BufferOutputStream()
    pq.write_table(pa.table(cols), sink)
    return sink.getvalue().to_pybytes()


MAP_JSON = b'{"drivable_areas": {}, "lane_segments": {}}'


@pytest.fixture
def scenes(tmp_path) -> list[Scene]:
    """av1 (full, irregular, test split) and av2 (with a map file, and a test split without)."""
    with_map = tmp_path / "m" / "scenario_s-1.parquet"
    write_files(tmp_path / "m", {with_map.name: b"", "log_map_archive_s-1.json": MAP_JSON})
    out = [
        parse_av1_csv("a/1.csv", av1_csv()),
        parse_av1_csv("a/2.csv", av1_csv(seed=2, city="MIA", gap_after=8)),
        parse_av1_csv("a/3.csv", av1_csv(seed=3, n_steps=20)),
        parse_av2_parquet(str(with_map), av2_parquet()),
        parse_av2_parquet("n/scenario_s-2.parquet", av2_parquet(T_OBS, "s-2")),
    ]
    assert [s.map_ref is None for s in out] == [True, True, True, False, True]
    assert out[1].timing.irregular and not out[2].has_future and not out[4].has_future
    return out


REJECTED = [
    DataError("a/4.csv", "empty file"),
    DataError("a/5.csv", "non-numeric value", "non-numeric X value 12.5m"),
    DataError("x.tar.xz:d/é 6.csv", "malformed CSV", "malformed CSV: Expected 6 columns, got 2"),
]


def assert_same(a: tuple[list[Scene], list[DataError]], b) -> None:
    assert_same_scenes(a[0], b[0])
    assert [(e.path, e.kind, e.reason, str(e)) for e in a[1]] == [
        (e.path, e.kind, e.reason, str(e)) for e in b[1]
    ]


def _opts(cache_dir: Path, **kw) -> LoadOptions:
    return LoadOptions(cache_dir=cache_dir, workers=1, progress=False, **kw)


@pytest.fixture
def folder(tmp_path) -> Path:
    files = {f"{i}.csv": av1_csv(seed=i) for i in range(4)}
    write_files(tmp_path / "data", files | {"9.csv": b""})
    return tmp_path / "data"


def _load(folder: Path, cache_dir: Path, **kw) -> LoadResult:
    return load_source(f"av1:{folder}", options=_opts(cache_dir, **kw))


def _packs(cache_dir: Path) -> list[Path]:
    """The stores (and any leftover) in a cache folder, not its manifests."""
    return (
        sorted(p for p in cache_dir.glob("*") if p.name != MANIFESTS) if cache_dir.exists() else []
    )


# ---------------------------------------------------------------- stores by key


def _scenes_of(loaded) -> tuple[list[Scene], list[DataError]]:
    dataset, rejected = loaded
    return list(dataset), rejected


def test_cache_store_round_trip(tmp_path, scenes):
    cache = SceneCache(tmp_path / "c")
    path = cache.save("k1", "test:a", [*scenes, *REJECTED])
    assert path == cache.path("k1") and path.parent == tmp_path / "c" and path.is_dir()
    assert_same(_scenes_of(cache.load("k1")), (scenes, REJECTED))
    assert cache.load("other") is None


def test_no_leftover_temporary_files(tmp_path, scenes):
    cache = SceneCache(tmp_path / "c")
    cache.save("k1", "test:a", scenes)
    cache.save("k1", "test:a", scenes[:1])  # replaced in place
    cache.save("k2", "test:b", REJECTED)
    assert _packs(tmp_path / "c") == [cache.path("k1"), cache.path("k2")]
    assert len(cache.load("k1")[0]) == 1


def test_cache_key():
    assert cache_key("av1", "a:1") == cache_key("av1", "a:1")
    assert len({cache_key("av1", "a:1"), cache_key("av2", "a:1"), cache_key("av1", "a", ":1")}) == 3


def test_a_code_edit_rebuilds_the_store_but_keeps_the_content_hash(folder, tmp_path, monkeypatch):
    """The store's key digests the parsing code; a run's content hash the files alone, so a run
    folder resumes after an edit of mpbench/data (its store is parsed again)."""
    from mpbench.core import cache_keys

    first = _load(folder, tmp_path / "c")
    monkeypatch.setattr(cache_keys, "code_digest", lambda: "edited")
    again = _load(folder, tmp_path / "c")
    assert again.cache == "miss" and len(_packs(tmp_path / "c")) == 2
    assert again.content_hash == first.content_hash


# ---------------------------------------------------------------- loads through the cache


def test_miss_then_hit(folder, tmp_path):
    first = _load(folder, tmp_path / "c")
    second = _load(folder, tmp_path / "c")
    assert (first.cache, second.cache) == ("miss", "hit")
    assert first.content_hash == second.content_hash
    assert_same((second.scenes, second.rejected), (first.scenes, first.rejected))
    assert len(_packs(tmp_path / "c")) == 1


def test_hit_does_not_parse(folder, tmp_path, monkeypatch):
    _load(folder, tmp_path / "c")

    def no_parse(*args, **kwargs):
        raise AssertionError("a cache hit parsed the files again")

    monkeypatch.setattr(bulk, "iter_outcomes", no_parse)
    assert _load(folder, tmp_path / "c").cache == "hit"


def test_same_size_same_mtime_edit_misses(folder, tmp_path):
    first = _load(folder, tmp_path / "c")
    path = folder / "2.csv"
    st = path.stat()
    path.write_bytes(path.read_bytes().replace(b",PIT", b",MIA"))
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert (path.stat().st_size, path.stat().st_mtime_ns) == (st.st_size, st.st_mtime_ns)
    again = _load(folder, tmp_path / "c")
    assert again.cache == "miss" and again.content_hash != first.content_hash
    assert [s.city for s in again.scenes] == ["PIT", "PIT", "MIA", "PIT"]


def test_cache_off_writes_nothing(folder, tmp_path):
    result = _load(folder, tmp_path / "c", cache=False)
    assert result.cache == "off" and len(result.scenes) == 4
    assert _packs(tmp_path / "c") == []


def _files_of(pack_path: Path) -> list[Path]:
    """The files a pack is made of (it may be one file or a folder of arrays)."""
    return (
        [pack_path]
        if pack_path.is_file()
        else sorted(p for p in pack_path.rglob("*") if p.is_file())
    )


CORRUPTIONS = {
    "garbage": lambda files: [f.write_bytes(b"garbage" * 100) for f in files],
    "truncated": lambda files: [f.write_bytes(f.read_bytes()[:100]) for f in files],
    "a part missing": lambda files: files[len(files) // 2].unlink(),
    "of an older format": lambda files: [
        f.write_text(json.dumps({**json.loads(f.read_text()), "format": STORE_FORMAT - 1}))
        for f in files
        if f.name == META
    ],
}


@pytest.mark.parametrize("how", sorted(CORRUPTIONS))
def test_corrupt_store_is_rebuilt(folder, tmp_path, how, capsys):
    _load(folder, tmp_path / "c")
    (pack_path,) = _packs(tmp_path / "c")
    # A store's files are never changed in place (a mapped file cut short under a reader is
    # SIGBUS): compare with a parse of its own, not with the views of the store cut here.
    first = _load(folder, tmp_path / "c", cache=False)
    CORRUPTIONS[how](_files_of(pack_path))
    again = _load(folder, tmp_path / "c")
    assert again.cache == "miss"
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith(f"mpbench: cache store {pack_path} is ") and line.endswith(": rebuilt")
    assert_same((again.scenes, again.rejected), (first.scenes, first.rejected))
    third = _load(folder, tmp_path / "c")
    assert third.cache == "hit"
    assert_same((third.scenes, third.rejected), (first.scenes, first.rejected))
    assert _packs(tmp_path / "c") == [pack_path]  # replaced, with nothing left beside it


def test_strict_raises_on_cached_rejection(folder, tmp_path, monkeypatch):
    assert _load(folder, tmp_path / "c").rejected_by_kind() == {"empty file": 1}
    monkeypatch.setattr(bulk, "iter_outcomes", lambda *a, **k: pytest.fail("parsed again"))
    with pytest.raises(DataError) as e:
        _load(folder, tmp_path / "c", strict=True)
    assert (e.value.path, e.value.kind) == (str(folder / "9.csv"), "empty file")


def test_archive_cached(tmp_path, folder):
    members = [(f"d/{p.name}", p.read_bytes()) for p in sorted(folder.iterdir())]
    archive = write_tar(tmp_path / "a.tar.xz", members)
    first = load_source(f"av1:{archive}", options=_opts(tmp_path / "c"))
    second = load_source(f"av1:{archive}", options=_opts(tmp_path / "c"))
    assert (first.cache, second.cache) == ("miss", "hit")
    assert_same((second.scenes, second.rejected), (first.scenes, first.rejected))


def test_renamed_archive_names_itself(tmp_path, folder):
    members = [(f"d/{p.name}", p.read_bytes()) for p in sorted(folder.iterdir())]
    old = write_tar(tmp_path / "old.tar.gz", members)
    load_source(f"av1:{old}", options=_opts(tmp_path / "c"))
    new = tmp_path / "new.tar.gz"
    new.write_bytes(old.read_bytes())
    (error,) = load_source(f"av1:{new}", options=_opts(tmp_path / "c")).rejected
    assert error.path.startswith("new.tar.gz"), error.path


# ---------------------------------------------------------------- where the cache lives


@pytest.fixture
def clean_env(monkeypatch, tmp_path):
    monkeypatch.delenv("MPBENCH_CACHE_DIR", raising=False)
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    return monkeypatch


def test_default_cache_dir_home(clean_env, tmp_path):
    assert default_cache_dir() == tmp_path / "home" / ".cache" / "mpbench"


def test_default_cache_dir_xdg(clean_env, tmp_path):
    clean_env.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_cache_dir() == tmp_path / "xdg" / "mpbench"


def test_default_cache_dir_mpbench(clean_env, tmp_path):
    clean_env.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    clean_env.setenv("MPBENCH_CACHE_DIR", str(tmp_path / "mine"))
    assert default_cache_dir() == tmp_path / "mine"
    assert SceneCache().root == tmp_path / "mine"
    clean_env.setenv("MPBENCH_CACHE_DIR", "")  # empty: unset
    assert default_cache_dir() == tmp_path / "xdg" / "mpbench"


def test_load_uses_env_cache_dir(clean_env, tmp_path, folder):
    clean_env.setenv("MPBENCH_CACHE_DIR", str(tmp_path / "env-cache"))
    result = load_source(f"av1:{folder}", options=LoadOptions(workers=1, progress=False))
    assert result.cache == "miss"
    assert len(_packs(tmp_path / "env-cache")) == 1
