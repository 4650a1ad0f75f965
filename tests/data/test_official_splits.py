"""A source laid out in the dataset's own split folders is read folder by folder."""

from __future__ import annotations

import pytest

from mpbench.core.errors import MpbenchError
from mpbench.data.bulk import LoadOptions
from mpbench.data.sources import load_source
from mpbench.data.splits import official_layout
from tests.data.av1_files import av1_csv, write_files

#: Argoverse 1's layout: train/ val/ test_obs/, each with data/*.csv; the test split has only
#: the 20 observed steps.
LAYOUT = {
    "train": (range(0, 6), 50),
    "val": (range(100, 103), 50),
    "test_obs": (range(200, 202), 20),
}


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    root = tmp_path_factory.mktemp("av1")
    for folder, (ids, steps) in LAYOUT.items():
        files = {f"{folder}/data/{i}.csv": av1_csv(n_steps=steps, seed=i) for i in ids}
        write_files(root, files)
    return root


@pytest.fixture(scope="module")
def opts(tmp_path_factory):
    return LoadOptions(cache_dir=tmp_path_factory.mktemp("cache"), progress=False)


def ids(result) -> set[str]:
    return {s.scene_id for s in result.scenes}


@pytest.mark.parametrize(
    ("split", "want"),
    [("train", range(0, 6)), ("val", range(100, 103)), ("test", range(200, 202))],
)
def test_each_split_is_its_folder(root, opts, split, want):
    res = load_source(f"av1:{root}", split, opts)
    assert ids(res) == {str(i) for i in want}
    assert res.split_kind == "official" and res.spec == f"av1:{root}"


def test_all_is_every_folder_with_one_hash_over_them(root, opts):
    res = load_source(f"av1:{root}", "all", opts)
    assert len(res.scenes) == 11 and res.split_kind == "official"
    val = load_source(f"av1:{root}", "val", opts)
    assert res.content_hash != val.content_hash


@pytest.mark.parametrize("path", ["val", "val/data"])
def test_a_split_folder_is_that_split_whole(root, opts, path):
    spec = f"av1:{root / path}"
    assert ids(load_source(spec, "val", opts)) == {"100", "101", "102"}
    assert len(load_source(spec, "all", opts).scenes) == 3
    with pytest.raises(MpbenchError, match=r"official val split, so --split train has no"):
        load_source(spec, "train", opts)


def test_a_missing_split_folder_is_named(tmp_path, opts):
    write_files(
        tmp_path, {f"{f}/data/{i}.csv": av1_csv(seed=i) for f in ("train", "val") for i in (1, 2)}
    )
    with pytest.raises(MpbenchError, match=r"no official test folder \(it has train, val\)"):
        load_source(f"av1:{tmp_path}", "test", opts)


def test_other_folders_keep_the_hash_split(tmp_path, opts):
    write_files(tmp_path, {f"data/{i}.csv": av1_csv(seed=i) for i in range(30)})
    assert official_layout(tmp_path) is None
    res = load_source(f"av1:{tmp_path}", "all", opts)
    assert res.split_kind == "hash" and len(res.scenes) == 30


def test_one_split_folder_beside_others_is_not_a_layout(tmp_path):
    (tmp_path / "train").mkdir()
    (tmp_path / "notes").mkdir()
    assert official_layout(tmp_path) is None
