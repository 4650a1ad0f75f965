"""Goal-point quality on crafted scenes, its table, the scene plot and `mpbench goals`."""

from __future__ import annotations

import numpy as np
import pytest

from mpbench.cli import main
from mpbench.core.task import AV2
from mpbench.models.goals import GoalSettings
from mpbench.report.goals import goal_quality, plot_scenes, render_goal_quality, true_end
from tests.models.test_goals import CROSS_ROAD, EAST_ROAD, road_map, scene_of, track

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_true_end_is_future_step_30_in_the_agent_frame():
    sc = scene_of(track(90.0, 10.0))  # north at 10 m/s: 30 m ahead after 30 steps
    np.testing.assert_allclose(true_end(sc), [30.0, 0.0], atol=1e-9)
    short = scene_of(track(0.0, 10.0, t=20))
    assert true_end(short) is None
    assert true_end(sc, AV2) is None  # 30 future steps: no step 60


def test_quality_at_argoverse_2s_task():
    """6 s ahead at 10 m/s: the true end 60 m ahead, on the no-map line of 32 points up to 1.5 x
    the radius H * v = 60 m (no acceleration term): 60 m is 0.9375 m from the point at 59.0625 m;
    the scores and the table say the task's horizon."""
    ahead = scene_of(track(0.0, 10.0, t=110, at=49), "ahead", t_obs=50)
    short = scene_of(track(0.0, 10.0, t=80, at=49), "30-steps", t_obs=50)
    q = goal_quality([ahead, short], None, GoalSettings(accel_mps2=0.0), AV2)
    assert q["unscored"] == 1 and q["all"]["n"] == 1
    assert q["all"]["mean_m"] == pytest.approx(0.9375, abs=1e-4)
    assert q["settings"]["horizon_s"] == 6.0 and q["settings"]["t_obs"] == 50
    text = render_goal_quality(q)
    assert "AV2 task: 5 s observed, 6 s predicted" in text
    assert "no future step 60" in text and "true end point (6 s)" in text


def test_quality_numbers_without_maps():
    """No map: the constant-velocity line, points at 45 m * k / 32 along the heading (radius
    H * v = 30 m). The end 30 m ahead is 0.46875 m from the point at 29.53125 m; an end 5 m to
    the side of that is sqrt(0.46875² + 5²) away."""
    ahead = scene_of(track(0.0, 10.0), "ahead")
    side_xy = track(0.0, 10.0)
    side_xy[20:, 1] += np.linspace(0.0, 5.0, 30)  # drifts 5 m to the left by step 30
    side = scene_of(side_xy, "side")
    short = scene_of(track(0.0, 10.0, t=20), "no-future")
    q = goal_quality([ahead, side, short], None, GoalSettings(accel_mps2=0.0))
    d = np.array([0.46875, np.hypot(0.46875, 5.0)])
    assert q["scenes"] == 3 and q["without_map"] == 3 and q["with_map"] == 0
    assert q["unscored"] == 1
    assert q["all"]["n"] == 2
    assert q["all"]["mean_m"] == pytest.approx(d.mean(), abs=1e-5)
    assert q["all"]["median_m"] == pytest.approx(np.median(d), abs=1e-5)
    assert q["all"]["within_2m"] == 0.5
    assert q["with_map_stats"]["n"] == 0
    assert q["fallbacks"]["no_map"] == 1.0
    assert q["min_radius_share"] == 0.0  # H * v = 30 m, over the minimum
    text = render_goal_quality(q, [("source", "crafted")])
    assert "| source" in text and "crafted" in text
    assert "within 2 m" in text and "50.0%" in text
    assert "no map: constant-velocity line" in text


def test_quality_with_a_map_straight_road():
    """On a straight road the first goal is the drawn cell nearest the constant-velocity end
    point: the true end 30 m ahead is within a metre of a goal (r = 512 of ~2,000 cells)."""
    scenes = [scene_of(track(0.0, 10.0), f"s{i}") for i in range(3)]
    q = goal_quality(scenes, [road_map(EAST_ROAD)] * 3)
    assert q["with_map"] == 3 and q["all"]["n"] == 3
    assert q["all"]["mean_m"] < 1.0
    assert q["all"]["within_2m"] == 1.0
    assert q["fallbacks"][""] == 1.0
    assert q["ms_per_scene"] > 0


def test_plot_writes_a_png(tmp_path):
    scenes = [scene_of(track(a, 9.0), f"s{a}") for a in (0.0, 30.0, 90.0)]
    maps = [road_map(EAST_ROAD, CROSS_ROAD), None, road_map(CROSS_ROAD)]
    pred = np.stack(
        [np.stack([track(a, 9.0)[20:], track(a + 10, 8.0)[20:]]) for a in (0.0, 30.0, 90.0)]
    )  # (S, K=2, 30, 2), city frame
    out = tmp_path / "goals.png"
    drawn = plot_scenes(scenes, maps, out, predictions=pred, n=4)
    assert drawn == [0, 2]  # the scenes with a map first
    assert out.read_bytes()[:8] == PNG_MAGIC
    out2 = tmp_path / "all.png"
    assert plot_scenes(scenes, maps, out2, indices=[1]) == [1]
    assert out2.read_bytes()[:8] == PNG_MAGIC


def test_cli_goals(capsys, tmp_path):
    png = tmp_path / "g.png"
    code = main(
        [
            "goals",
            "synthetic:agents=6,scenes=12",
            "--map",
            "auto",
            "--split",
            "all",
            "--png",
            str(png),
            "--n-goals",
            "16",
            "--cache-dir",
            str(tmp_path / "cache"),
        ]
    )
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "n_goals=16" in out and "within 2 m" in out and "| with a map" in out
    assert png.read_bytes()[:8] == PNG_MAGIC


def test_cli_goals_bad_forgetting(capsys):
    code = main(["goals", "synthetic:scenes=2", "--forgetting", "1.5"])
    _, err = capsys.readouterr()
    assert code == 2 and "forgetting" in err and len(err.splitlines()) == 1
