"""Errors by trajectory class and agent count: scenes classified by their true future."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mpbench.eval.breakdown import agent_bucket, bucket_names, scene_groups, trajectory_class
from mpbench.eval.metrics import MetricSettings, score
from mpbench.report.lookup import pick
from mpbench.run.scored import breakdown_records
from tests.scenes import make_scene

HEADING = 0.7  #: the focal agent's heading in the city frame, radians (any will do)


def _arc(n: int, step: float, turn: float) -> np.ndarray:
    """n points of a path of `step` metres a step turning by `turn` radians in all, local frame
    starting one step ahead of the origin along +x."""
    yaw = np.cumsum(np.full(n, turn / n))
    return np.cumsum(np.stack([np.cos(yaw), np.sin(yaw)], -1) * step, axis=0)


def focal_scene(future_local: np.ndarray, speed: float = 8.0, n_agents: int = 3):
    """A scene whose focal agent drives straight at `speed` for 2 s along HEADING, then along
    `future_local` (30 points in its frame at the last observed step)."""
    s = make_scene(n_agents, with_gaps=False)
    c, si = np.cos(HEADING), np.sin(HEADING)
    rot = np.array([[c, -si], [si, c]])
    origin = s.xy[0, 19]
    obs = origin + (np.arange(-19, 1)[:, None] * speed * 0.1) * np.array([c, si])
    fut = origin + future_local @ rot.T
    xy = s.xy.copy()
    xy[0] = np.concatenate([obs, fut])
    return replace(s, xy=xy)


@pytest.mark.parametrize(
    ("future", "expected"),
    [
        (_arc(30, 0.8, 0.0), "straight"),
        (_arc(30, 0.8, 0.3), "straight"),  # a gentle curve, 17 degrees
        (_arc(30, 0.8, np.pi / 2), "left"),
        (_arc(30, 0.8, -np.pi / 2), "right"),
        (
            np.concatenate([_arc(10, 0.9, np.pi), _arc(10, 0.9, np.pi)[-1] - _arc(20, 1.0, 0.0)]),
            "U-turn",
        ),
        (np.cumsum(np.full((30, 2), [0.01, 0.0]), axis=0), "stationary"),
    ],
)
def test_classes_of_the_true_future(future, expected):
    speed = 0.5 if expected == "stationary" else 8.0
    assert trajectory_class(focal_scene(future, speed), 30) == expected


def test_buckets_cover_every_count_once():
    assert bucket_names() == ("1-10", "11-30", "31-60", "61+")
    assert [agent_bucket(n) for n in (1, 10, 11, 30, 31, 60, 61, 500)] == [
        "1-10", "1-10", "11-30", "11-30", "31-60", "31-60", "61+", "61+",
    ]  # fmt: skip


def test_records_are_the_group_means_of_the_per_scene_scores():
    futures = [_arc(30, 0.8, t) for t in (0.0, 0.0, np.pi / 2, -np.pi / 2)]
    scenes = [focal_scene(f, n_agents=n) for f, n in zip(futures, (3, 12, 12, 40), strict=True)]
    groups = scene_groups(scenes, 30)
    assert [g[0] for g in groups] == ["class=straight"] * 2 + ["class=left", "class=right"]
    truth = np.stack([s.xy_fut[s.focal] for s in scenes])
    rng = np.random.default_rng(0)
    pred = truth[:, None] + rng.normal(0, 2, (4, 6, 30, 2))
    s = score(pred, np.full((4, 6), 1 / 6), truth, 6, MetricSettings())
    recs = breakdown_records("m", s, groups, "test", "fde")
    assert {r.kind for r in recs} == {"breakdown"}
    assert pick(recs, "m", "minFDE", k=6, group="class=straight") == pytest.approx(s.fde[:2].mean())
    assert pick(recs, "m", "MR", k=6, group="agents=11-30") == pytest.approx(s.miss[1:3].mean())
    straight = [r for r in recs if r.group == "class=straight"]
    assert {r.n for r in straight} == {2} and {r.min_criterion for r in straight} == {"fde"}
    # a group's records never stand in for the whole split's
    assert pick(recs, "m", "minFDE", k=6) is None
