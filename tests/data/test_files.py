"""Where a source's files come from: listing, content digests, and tar archives as a stream."""

from __future__ import annotations

import io
import lzma
import os
import tarfile
import zlib
from pathlib import Path

import pytest

from mpbench.core.errors import DataError
from mpbench.data.files import (
    content_digest,
    digest_file,
    digest_files,
    iter_archive,
    list_files,
    list_names,
)
from tests.data.av1_files import av1_csv, write_files, write_tar

ARCHIVES = [".tar", ".tar.gz", ".tar.xz"]


def _data_error(fn, *args) -> DataError:
    with pytest.raises(DataError) as e:
        fn(*args)
    return e.value


def _read_all(path: Path) -> list[tuple[str, bytes]]:
    return list(iter_archive(path, ".csv"))


def _assert_one_line(e: DataError, path: Path) -> None:
    assert str(e).startswith(f"{path}: ") and "\n" not in str(e), str(e)
    assert e.path == str(path)


def _sequences(n: int = 8) -> list[tuple[str, bytes]]:
    """Real-looking Argoverse 1 members: a folder of generated 50-step CSVs."""
    return [(f"av1/data/{i}.csv", av1_csv(seed=i)) for i in range(n)]


# ---------------------------------------------------------------- list_files


def test_list_single_file(tmp_path):
    (path,) = write_files(tmp_path, {"one.csv": b"x"})
    assert list_files(path, ".csv") == [path]
    upper = write_files(tmp_path, {"TWO.CSV": b"x"})[0]
    assert list_files(upper, ".csv") == [upper]  # a file named on the command line: any case


def test_list_folder_recursive_sorted(tmp_path):
    paths = write_files(
        tmp_path,
        {
            "d/b.csv": b"1",
            "d/a/deep/er/c.csv": b"2",
            "d/a/z.csv": b"3",
            "d/10.csv": b"4",
            "d/2.csv": b"5",
            "d/notes.txt": b"skip",
            "d/a/c.csv.bak": b"skip",
        },
    )
    (tmp_path / "d" / "folder.csv").mkdir()  # a folder named like a data file is not one
    got = list_files(tmp_path / "d", ".csv")
    assert got == [p for p in paths if p.suffix == ".csv"]
    names = [p.relative_to(tmp_path / "d").as_posix() for p in got]
    assert names == ["10.csv", "2.csv", "a/deep/er/c.csv", "a/z.csv", "b.csv"]  # string order


def test_list_pattern(tmp_path):
    write_files(
        tmp_path, {"scenario_b.parquet": b"", "x/scenario_a.parquet": b"", "o.parquet": b""}
    )
    got = list_files(tmp_path, ".parquet", "scenario_*")
    assert [p.name for p in got] == ["scenario_b.parquet", "scenario_a.parquet"]  # by full path


def test_list_wrong_suffix(tmp_path):
    (path,) = write_files(tmp_path, {"data.txt": b"TIMESTAMP"})
    e = _data_error(list_files, path, ".csv")
    assert e.kind == "wrong file type" and ".csv" in e.reason
    _assert_one_line(e, path)


def test_list_not_found(tmp_path):
    path = tmp_path / "missing"
    e = _data_error(list_files, path, ".csv")
    assert e.kind == "not found"
    _assert_one_line(e, path)


def test_list_empty_folder(tmp_path):
    (tmp_path / "empty").mkdir()
    e = _data_error(list_files, tmp_path / "empty", ".csv")
    assert e.kind == "no data files" and "*.csv" in e.reason
    _assert_one_line(e, tmp_path / "empty")
    write_files(tmp_path / "other", {"a.txt": b"", "sub/b.json": b""})
    assert _data_error(list_files, tmp_path / "other", ".csv").kind == "no data files"


# ---------------------------------------------------------------- digests


def test_digest_changes_with_content_at_same_size(tmp_path):
    a, b = write_files(tmp_path, {"a.csv": b"x" * 100, "b.csv": b"x" * 100})
    assert digest_file(a) == digest_file(b)
    before = digest_file(a)
    a.write_bytes(b"x" * 99 + b"y")
    assert a.stat().st_size == b.stat().st_size
    assert digest_file(a) != before
    assert digest_files([a, b]) == [digest_file(a), digest_file(b)]  # in the order given
    assert digest_files([b, a]) == [digest_file(b), digest_file(a)]


def test_digest_files_many(tmp_path):
    paths = write_files(tmp_path, {f"{i}.csv": str(i).encode() for i in range(20)})
    digests = digest_files(paths)
    assert digests == [digest_file(p) for p in paths] and len(set(digests)) == 20


# ---------------------------------------------------------------- archives


@pytest.mark.parametrize("ext", ARCHIVES)
def test_iter_archive_order_and_filtering(tmp_path, ext):
    members = [
        ("seq/", None),
        ("seq/data/", None),
        ("seq/data/3.csv", b"three"),
        ("seq/README.txt", b"not data"),
        ("seq/data/1.csv", b"one"),
        ("seq/data/dir.csv/", None),  # a folder named like a data file
        ("seq/data/sub/2.csv", b""),  # an empty member is still a member
        ("seq/data/UPPER.CSV", b"upper"),
    ]
    path = write_tar(tmp_path / f"a{ext}", members)
    assert _read_all(path) == [
        ("seq/data/3.csv", b"three"),  # archive order, not sorted
        ("seq/data/1.csv", b"one"),
        ("seq/data/sub/2.csv", b""),
        ("seq/data/UPPER.CSV", b"upper"),
    ]


def test_iter_archive_skips_links(tmp_path):
    path = tmp_path / "links.tar"
    with tarfile.open(path, "w") as tar:
        info = tarfile.TarInfo("d/1.csv")
        info.size = 3
        tar.addfile(info, io.BytesIO(b"one"))
        link = tarfile.TarInfo("d/link.csv")
        link.type, link.linkname = tarfile.SYMTYPE, "1.csv"
        tar.addfile(link)
    assert _read_all(path) == [("d/1.csv", b"one")]


def test_iter_archive_pattern(tmp_path):
    members = [
        ("s/scenario_a.parquet", b"a"),
        ("s/other.parquet", b"o"),
        ("scenario_b.parquet", b"b"),
    ]
    path = write_tar(tmp_path / "av2.tar", members)
    got = list(iter_archive(path, ".parquet", "scenario_*"))
    assert got == [("s/scenario_a.parquet", b"a"), ("scenario_b.parquet", b"b")]


def test_iter_archive_compression_from_content(tmp_path):
    gz = write_tar(tmp_path / "a.tar.gz", [("1.csv", b"one")])
    mislabelled = tmp_path / "a.tar"
    mislabelled.write_bytes(gz.read_bytes())
    assert _read_all(mislabelled) == [("1.csv", b"one")]


def test_iter_archive_real_looking(tmp_path):
    members = _sequences()
    for ext in ARCHIVES:
        assert _read_all(write_tar(tmp_path / f"av1{ext}", members)) == members


def test_iter_archive_not_found(tmp_path):
    e = _data_error(_read_all, tmp_path / "missing.tar.xz")
    assert e.kind == "not found"
    _assert_one_line(e, tmp_path / "missing.tar.xz")


GARBAGE = {
    "text": b"this is not an archive at all\n" * 40,
    "short": b"garbage",
    "empty": b"",
    "xz magic, then garbage": b"\xfd7zXZ\x00" + b"\x13" * 600,
    "gzip magic, then garbage": b"\x1f\x8b\x08\x00" + b"\x13" * 600,
}


@pytest.mark.parametrize("case", sorted(GARBAGE))
def test_garbage_archive(tmp_path, case):
    path = tmp_path / "x.tar.xz"
    path.write_bytes(GARBAGE[case])
    e = _data_error(_read_all, path)
    assert e.kind == "corrupt archive", str(e)
    _assert_one_line(e, path)


@pytest.mark.parametrize("ext", ARCHIVES)
def test_truncated_archive(tmp_path, ext):
    full = write_tar(tmp_path / f"full{ext}", _sequences()).read_bytes()
    path = tmp_path / f"cut{ext}"
    path.write_bytes(full[: len(full) // 2])
    e = _data_error(_read_all, path)
    assert e.kind == "corrupt archive", str(e)
    _assert_one_line(e, path)


def _cut_in_header(tar: bytes, compressed: bytes, decompressor) -> int:
    """A length of `compressed` whose decompressed prefix ends inside the tar header of a member
    after the first: tarfile alone stops there quietly, as if the archive had ended."""
    with tarfile.open(fileobj=io.BytesIO(tar)) as t:
        headers = [m.offset for m in t.getmembers()][1:]
    out = 0
    for i in range(len(compressed)):
        out += len(decompressor.decompress(compressed[i : i + 1]))
        if any(h <= out < h + tarfile.BLOCKSIZE for h in headers):
            return i + 1
    raise RuntimeError("no cut of the compressed stream ends in a tar header")


def _gzip(data: bytes) -> bytes:
    c = zlib.compressobj(wbits=31)
    return c.compress(data) + c.flush()


COMPRESSORS = {
    ".tar.xz": (lzma.compress, lzma.LZMADecompressor),
    ".tar.gz": (_gzip, lambda: zlib.decompressobj(wbits=31)),
}


@pytest.mark.parametrize("ext", sorted(COMPRESSORS))
def test_compressed_stream_cut_in_a_header(tmp_path, ext):
    compress, decompressor = COMPRESSORS[ext]
    tar = write_tar(tmp_path / "plain.tar", _sequences()).read_bytes()
    compressed = compress(tar)
    path = tmp_path / f"cut{ext}"
    path.write_bytes(compressed[: _cut_in_header(tar, compressed, decompressor())])
    e = _data_error(_read_all, path)
    assert e.kind == "corrupt archive", str(e)
    _assert_one_line(e, path)


@pytest.mark.parametrize("where", ["at a header", "inside a header", "before the end marker"])
def test_tar_cut_between_members(tmp_path, where):
    full = write_tar(tmp_path / "full.tar", _sequences()).read_bytes()
    with tarfile.open(tmp_path / "full.tar") as t:
        members = t.getmembers()
    third = members[3].offset
    last_end = members[-1].offset_data + members[-1].size
    cut = {"at a header": third, "inside a header": third + 100, "before the end marker": last_end}
    path = tmp_path / "cut.tar"
    path.write_bytes(full[: cut[where]])
    e = _data_error(_read_all, path)
    assert e.kind == "corrupt archive", str(e)
    _assert_one_line(e, path)


def test_list_names_in_path_order(tmp_path, monkeypatch):
    """Strings in the order (and spelling) of sorted Paths: sub-folders interleave by name."""
    names = ["z.csv", "sub/a.csv", "sub-x/b.csv", "a b/c.csv", "sub/deeper/q.csv", "A.csv"]
    names += ["ab/x.csv", "abc/y.csv", "ab.csv", "sub/deeper.csv"]
    write_files(tmp_path / "d", {n: b"x" for n in names})
    monkeypatch.chdir(tmp_path / "d")
    for arg in (str(tmp_path / "d"), ".", "./", "sub", "./sub", "sub/"):
        walked = sorted(Path(r) / n for r, _, ns in os.walk(arg) for n in ns)
        assert list_names(Path(arg), ".csv") == [str(p) for p in walked], arg
        assert list_files(Path(arg), ".csv") == walked


def test_content_digest(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.write_bytes(b"x" * 10_000_000)
    b.write_bytes(b"x" * 9_999_999 + b"y")
    assert content_digest(a) != content_digest(b) and len(content_digest(a)) == 32
    assert digest_files([a, b], content_digest) == [content_digest(a), content_digest(b)]
    assert content_digest(tmp_path / "none").startswith("unreadable:")
