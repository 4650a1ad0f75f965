"""The `synthetic` data source: options, clear errors, its own splits, the cache, processes."""

from __future__ import annotations

import numpy as np
import pytest

from mpbench.core.errors import MpbenchError
from mpbench.data.bulk import LoadOptions
from mpbench.data.sources import load_source
from mpbench.data.synthetic import world_map
from mpbench.data.synthetic.source import (
    DEFAULT_SPLITS,
    MAX_AGENTS,
    SyntheticOptions,
    parse_options,
)
from tests.scenes import assert_same_scene

OFF = LoadOptions(cache=False, workers=1, progress=False)


def test_options():
    assert parse_options("") == SyntheticOptions()
    o = parse_options("agents=64, scenes=100,seed=3,world=2")
    assert o == SyntheticOptions(agents=64, scenes=100, seed=3, world=2)
    assert o.split_sizes() == {"train": 80, "val": 10, "test": 10}
    assert SyntheticOptions().split_sizes() == DEFAULT_SPLITS
    assert sum(parse_options("scenes=7").split_sizes().values()) == 7


@pytest.mark.parametrize(
    ("arg", "words"),
    [
        ("agents=0", ["agents=0", "agents must be 1 to 512"]),
        ("agents=513", ["agents=513", "agents must be 1 to 512"]),
        ("scenes=-1", ["scenes=-1", "scenes must be 1 or more"]),
        ("scenes=0", ["scenes must be 1 or more"]),
        ("foo=1", ["unknown option 'foo'", "agents, scenes, seed, world"]),
        ("agents=x", ["agents must be an integer", "'x'"]),
        ("agents", ["'agents' is not KEY=VALUE"]),
        ("seed=1,seed=2", ["seed is given twice"]),
        ("seed=-1", ["seed must be 0 or more"]),
    ],
)
def test_bad_options_are_one_line_errors(arg, words):
    with pytest.raises(MpbenchError) as e:
        load_source(f"synthetic:{arg}", options=OFF)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"synthetic:{arg}: ")
    for w in words:
        assert w in msg
    assert MAX_AGENTS == 512


def test_splits_are_its_own():
    every = load_source("synthetic:scenes=20,agents=3", "all", OFF).scenes
    assert [s.scene_id.split("-")[-2] for s in every] == ["train"] * 16 + ["val"] * 2 + ["test"] * 2
    for split, n in (("train", 16), ("val", 2), ("test", 2)):
        got = load_source("synthetic:scenes=20,agents=3", split, OFF).scenes
        assert len(got) == n and all(f"-{split}-" in s.scene_id for s in got)
        # A split generated alone is the same as within the whole set.
        for s in got:
            assert_same_scene(s, next(x for x in every if x.scene_id == s.scene_id))


def test_deterministic_and_seeded():
    a = load_source("synthetic:scenes=10,seed=1", "val", OFF).scenes
    b = load_source("synthetic:scenes=10,seed=1", "val", OFF).scenes
    c = load_source("synthetic:scenes=10,seed=2", "val", OFF).scenes
    assert_same_scene(a[0], b[0])
    assert a[0].scene_id != c[0].scene_id
    assert a[0].n_agents != c[0].n_agents or not np.allclose(a[0].xy[1, 0], c[0].xy[1, 0])


def test_cache_makes_a_repeat_load_a_hit(tmp_path):
    opts = LoadOptions(cache_dir=tmp_path, workers=1, progress=False)
    first = load_source("synthetic:scenes=10,agents=5", "all", opts)
    again = load_source("synthetic:scenes=10,agents=5", "all", opts)
    other = load_source("synthetic:scenes=10,agents=6", "val", opts)
    assert (first.cache, again.cache, other.cache) == ("miss", "hit", "miss")
    assert first.content_hash == again.content_hash
    assert len(again.scenes) == 10
    for a, b in zip(first.scenes, again.scenes, strict=True):
        assert_same_scene(a, b)
    assert load_source("synthetic:scenes=10,agents=5", "val", OFF).cache == "off"


def test_processes_give_the_same_scenes():
    one = load_source("synthetic:scenes=80,agents=4", "train", OFF).scenes
    two = load_source(
        "synthetic:scenes=80,agents=4", "train", LoadOptions(cache=False, workers=2, progress=False)
    ).scenes
    assert len(one) == len(two) == 64
    for a, b in zip(one, two, strict=True):
        assert_same_scene(a, b)


def test_map_ref_names_the_world():
    (s,) = load_source("synthetic:scenes=1,world=1", "train", OFF).scenes
    assert s.map_ref == "synthetic:seed=1" and "-w1-" in s.scene_id
    m = world_map(int(s.map_ref.split("seed=")[1]))
    assert m.contains(s.xy[s.focal]).mean() > 0.9
