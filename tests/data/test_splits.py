"""Train / val / test splits by a hash of the scene id: deterministic, and ~80 / 10 / 10."""

from __future__ import annotations

import random
from collections import Counter

import pytest

from mpbench.core.errors import MpbenchError
from mpbench.core.scene import Scene
from mpbench.data.splits import SPLIT_SHARES, SPLITS, select_split, split_of
from tests.scenes import make_scene


def scene(scene_id: str) -> Scene:
    """A one-agent scene: all a split or a source registry looks at is the id."""
    return make_scene(1, scene_id=scene_id)


IDS = [str(i) for i in range(20_000)]


def test_split_of_deterministic():
    first = [split_of(i) for i in IDS[:500]]
    assert [split_of(i) for i in IDS[:500]] == first
    assert set(first) == set(SPLITS)
    # Pinned: the assignment must not drift between versions or machines.
    not_train = {i: split_of(i) for i in IDS[:40] if split_of(i) != "train"}
    assert not_train == {
        "4": "val",
        "12": "test",
        "14": "val",
        "21": "val",
        "23": "test",
        "24": "val",
        "38": "val",
    }


def test_split_of_depends_on_seed():
    other = [split_of(i, seed="another-seed") for i in IDS[:1000]]
    assert other != [split_of(i) for i in IDS[:1000]]


def test_shares_over_20000_ids():
    counts = Counter(split_of(i) for i in IDS)
    for name, share in zip(SPLITS, SPLIT_SHARES, strict=True):
        assert abs(counts[name] / len(IDS) - share) <= 0.015, (name, counts)


def test_select_split_independent_of_order():
    scenes = [scene(i) for i in IDS[:2000]]
    shuffled = scenes[:]
    random.Random(0).shuffle(shuffled)
    for name in SPLITS:
        ids = {s.scene_id for s in select_split(scenes, name)}
        assert ids == {s.scene_id for s in select_split(shuffled, name)}
        assert ids == {s.scene_id for s in select_split(scenes[:700], name)} | {
            s.scene_id for s in select_split(scenes[700:], name)
        }  # adding or removing scenes moves no other scene


def test_select_split_keeps_order_and_partitions():
    scenes = [scene(i) for i in IDS[:1000]]
    parts = {name: select_split(scenes, name) for name in SPLITS}
    for part in parts.values():
        assert [s.scene_id for s in part] == sorted((s.scene_id for s in part), key=int)
    assert sorted(s.scene_id for p in parts.values() for s in p) == sorted(IDS[:1000])
    assert all(split_of(s.scene_id) == name for name, p in parts.items() for s in p)


def test_select_all():
    scenes = [scene(i) for i in IDS[:50]]
    assert select_split(scenes, "all") == scenes
    assert select_split([], "all") == [] and select_split([], "val") == []


@pytest.mark.parametrize("bad", ["validation", "", "ALL", "Train"])
def test_unknown_split(bad):
    with pytest.raises(MpbenchError) as e:
        select_split([scene("1")], bad)
    msg = str(e.value)
    assert msg.startswith("--split") and repr(bad) in msg and "\n" not in msg
    assert all(name in msg for name in (*SPLITS, "all"))
