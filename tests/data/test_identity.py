"""Scenes and sets of scenes by content: digests that no id, file or fill value changes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mpbench.core.errors import MpbenchError
from mpbench.core.scene import scene_digest
from mpbench.data.cache import SceneCache
from mpbench.data.identity import check_disjoint, overlap, set_digest
from tests.scenes import make_scene


def test_a_scene_digest_ignores_its_id_and_the_fill_of_invalid_steps():
    s = make_scene(seed=1)
    other_id = dataclasses.replace(s, scene_id="renamed", source="av2", map_ref="m.json")
    xy = s.xy.copy()
    xy[~s.valid] = -1.0  # a parser that fills gaps with another value
    refilled = dataclasses.replace(s, xy=xy)
    assert scene_digest(s) == scene_digest(other_id) == scene_digest(refilled)


@pytest.mark.parametrize("field", ["xy", "valid", "timestamps", "focal", "track_ids"])
def test_a_scene_digest_sees_any_change_of_content(field):
    s = make_scene(seed=1)
    value = getattr(s, field)
    if field == "xy":
        value = value.copy()
        value[0, 5, 0] += 1e-9  # a nanometre at one step of the focal agent
    elif field == "valid":
        value = value.copy()
        value[0, 3] = False
    elif field == "timestamps":
        value = value + 1e-6
    elif field == "focal":
        value = 1
    else:
        value = np.array(["x", *value[1:]])
    assert scene_digest(dataclasses.replace(s, **{field: value})) != scene_digest(s)


def test_a_store_keeps_each_scenes_digest(tmp_path):
    scenes = [make_scene(seed=i, scene_id=f"s{i}") for i in range(5)]
    SceneCache(tmp_path).save("k", "test:x", scenes)
    stored, _ = SceneCache(tmp_path).load("k")
    assert stored.digests() == [scene_digest(s) for s in scenes]
    assert [s.digest for s in stored] == stored.digests()


def test_a_set_digest_is_of_the_multiset():
    assert set_digest(["a", "b", "b"]) == set_digest(["b", "a", "b"])
    assert set_digest(["a", "b"]) != set_digest(["a", "b", "b"])


def test_overlap_counts_copies_under_other_ids():
    o = overlap(["1", "2", "3"], ["d1", "d2", "d3"], ["2", "x"], ["d2", "d3"])
    assert (o.n, o.same_id) == (2, 1)
    assert not overlap(["1"], ["d1"], ["1"], ["other"])  # the same id, other content: not shared


def test_check_disjoint_is_one_line_naming_both():
    a = [make_scene(seed=i, scene_id=f"a{i}") for i in range(3)]
    b = [dataclasses.replace(a[1], scene_id="b1"), make_scene(seed=9)]
    check_disjoint(a, "fit", [make_scene(seed=9)], "scored")
    with pytest.raises(
        MpbenchError, match=r"^fit and scored share 1 of 3 scenes by content \(0 "
    ) as e:
        check_disjoint(a, "fit", b, "scored")
    assert "\n" not in str(e.value)
