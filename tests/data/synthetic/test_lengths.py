"""Scene lengths: AV1-sized scenes stay what they were; other lengths are their own scenes."""

from __future__ import annotations

import hashlib
from dataclasses import replace

import numpy as np
import pytest

from mpbench.core.scene import FOCAL_TRACK, SCORED_TRACK, TRACK_FRAGMENT, UNSCORED_TRACK, Scene
from mpbench.core.task import AV1, AV2, Task, parse_task
from mpbench.data.bulk import LoadOptions
from mpbench.data.sources import load_source
from mpbench.data.synthetic.calibration import scene_stats
from mpbench.data.synthetic.scenes import make_scenes, settings_for
from mpbench.data.synthetic.source import SyntheticOptions, requests
from mpbench.data.synthetic.world import build_world

#: sha256 of the first 20 scenes of each split of `synthetic` (`scene_digest`), computed with
#: the generator as it was before scenes of other lengths existed (commit 1e3e4aa). Committed
#: AV1 results rest on these scenes: any change to them must be deliberate (GENERATOR_VERSION).
AV1_DIGESTS = {
    "train": "42ddd1296671bcf132aae4d60a27e043967e1f8a95bffd2c7901e17b648ea011",
    "val": "2223792d2eb74621c7d51b5bb8fbdb89d5f3ec85e119d69e0140f97cf611bb24",
    "test": "c843322ce6197d81c2e10e23f7e784544ed9657d6ddae951a16ebbfd74bb92cc",
}
FIRST = 20


def scene_digest(scenes: list[Scene]) -> str:
    """A digest of everything a scene holds: ids, labels, positions, validity, timestamps."""
    h = hashlib.sha256()
    for s in scenes:
        for text in (s.scene_id, s.city, s.map_ref, *s.track_ids, *s.object_types):
            h.update(text.encode() + b"\0")
        for a in (s.xy, s.valid, s.timestamps, s.categories, np.array([s.focal, s.av, s.t_obs])):
            h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("split", sorted(AV1_DIGESTS))
def test_av1_scenes_are_unchanged(split):
    reqs = requests(SyntheticOptions(), split)[:FIRST]
    assert reqs[0][0] == f"syn0-{split}-000000"
    assert scene_digest(make_scenes(build_world(0), reqs)) == AV1_DIGESTS[split]


OFF = LoadOptions(cache=False, workers=1, progress=False)


def _load(spec: str, split: str, task: Task | None, **kw):
    return load_source(spec, split, replace(OFF, task=task, **kw))


def test_the_default_task_is_av1():
    a = _load("synthetic:scenes=10,agents=6", "val", None)
    b = _load("synthetic:scenes=10,agents=6", "val", AV1)
    c = _load("synthetic:scenes=10,agents=6", "val", parse_task("obs=20,horizon=30"))
    assert a.content_hash == b.content_hash == c.content_hash
    assert scene_digest(a.scenes) == scene_digest(b.scenes) == scene_digest(c.scenes)
    assert {(s.t_obs, s.t_fut) for s in a.scenes} == {(20, 30)}


@pytest.mark.parametrize(
    ("task", "tag"), [(AV2, "o50f60"), (parse_task("obs=8,horizon=12"), "o8f12")]
)
def test_other_lengths_are_sets_of_their_own(task, tag):
    av1 = _load("synthetic:scenes=20,agents=6", "all", None)
    got = _load("synthetic:scenes=20,agents=6", "all", task)
    assert got.content_hash != av1.content_hash
    assert [s.scene_id for s in got.scenes] == [
        s.scene_id.replace("-a6-", f"-a6-{tag}-") for s in av1.scenes
    ]
    for s in got.scenes:
        assert (s.t_obs, s.t_fut) == (task.t_obs, task.horizon)
        assert s.xy.shape == (6, task.t_obs + task.horizon, 2) and s.n_agents == 6
    # Drawn from seeds of their own: not the AV1 scene cut longer or shorter.
    pairs = zip(av1.scenes, got.scenes, strict=True)
    assert not any((a.xy[a.focal, 0] == b.xy[b.focal, 0]).all() for a, b in pairs)


def test_a_split_of_another_length_is_generated_alone_and_cached(tmp_path):
    every = _load("synthetic:scenes=20", "all", AV2, cache=True, cache_dir=tmp_path)
    val = _load("synthetic:scenes=20", "val", AV2, cache=True, cache_dir=tmp_path)
    again = _load("synthetic:scenes=20", "val", AV2, cache=True, cache_dir=tmp_path)
    assert (every.cache, val.cache, again.cache) == ("miss", "hit", "hit")
    assert scene_digest(val.scenes) == scene_digest(every.scenes[16:18])
    assert scene_digest(again.scenes) == scene_digest(val.scenes)
    assert _load("synthetic:scenes=20", "val", AV1, cache=True, cache_dir=tmp_path).cache == "miss"


@pytest.mark.parametrize(("t_obs", "t_fut"), [(2, 1), (10, 100), (109, 1)])
def test_the_shortest_and_longest_scenes(t_obs, t_fut):
    reqs = [(f"x{i}", (5, i), n) for i, n in enumerate((None, 1, 2, 40))]
    for s in make_scenes(build_world(0), reqs, settings_for(t_obs, t_fut)):
        assert (s.t_obs, s.t_fut) == (t_obs, t_fut) and s.valid[s.focal].all()
        assert s.valid.any(axis=1).all() and np.isfinite(s.xy[s.valid]).all()
    assert scene_stats([s])["lengths"] == f"{t_obs}+{t_fut}"


@pytest.fixture(scope="module")
def av2_scenes():
    st = settings_for(AV2.t_obs, AV2.horizon)
    reqs = [(f"syn-av2-{i:02d}", (31, i), None) for i in range(24)]
    reqs += [("syn-one", (31, 98), 1), ("syn-two", (31, 99), 2)]
    return make_scenes(build_world(0), reqs, st)


def test_av2_length_scenes_are_recorded_as_argoverse_2_records_them(av2_scenes):
    for s in av2_scenes:
        assert (s.t_obs, s.t_fut, s.dt) == (50, 60, 0.1)
        np.testing.assert_allclose(np.diff(s.timestamps), 0.1, atol=1e-6)  # exactly 10 Hz
        assert s.valid[s.focal].all() and s.categories[s.focal] == FOCAL_TRACK
        for a in range(s.n_agents):  # one run each, no gaps, at least 1 s
            steps = np.flatnonzero(s.valid[a])
            assert len(steps) >= 10 and (np.diff(steps) == 1).all()
        assert set(s.object_types) <= {"vehicle", "pedestrian"}
        assert s.object_types[s.focal] == "vehicle"
        assert set(s.categories) <= {TRACK_FRAGMENT, UNSCORED_TRACK, SCORED_TRACK, FOCAL_TRACK}
        full = s.valid.all(axis=1)
        assert (full[s.categories != TRACK_FRAGMENT]).all() and not full[s.categories == 0].any()
        ids = list(s.track_ids)
        if s.n_agents >= 2:  # as in Argoverse 2 files: the AV last, as "AV", the rest ascending
            assert s.av == s.n_agents - 1 and ids[-1] == "AV" and s.categories[-1] == UNSCORED_TRACK
            assert s.valid[s.av].all()
        else:
            assert s.av == -1
        assert ids == sorted(ids) and len(set(ids)) == len(ids)
    assert sum(s.n_agents for s in av2_scenes[:24]) / 24 > 40  # Argoverse 2 scenes are busier
    many = np.concatenate([s.categories for s in av2_scenes])
    assert {SCORED_TRACK, UNSCORED_TRACK, TRACK_FRAGMENT} <= set(many)


def test_av2_length_scenes_hold_together_over_11_s(av2_scenes):
    world = build_world(0)
    for s in av2_scenes:
        f = s.xy[s.focal]
        assert world.map.contains(f).mean() > 0.95  # on the road throughout
        speed = np.hypot(*np.diff(f, axis=0).T) / 0.1
        assert speed.max() < 35 and speed.mean() >= 2.0 - 0.2  # a moving vehicle, never a jump
        if s.av >= 0:
            near = np.hypot(*(s.xy[s.focal, s.t_obs - 1] - s.xy[s.av, s.t_obs - 1]))
            assert near < 150
