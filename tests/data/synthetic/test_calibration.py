"""Calibration statistics, on scenes whose answers are known, and the synthetic world's order."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mpbench.core.scene import NO_CATEGORY, Scene
from mpbench.data.sources import load_source
from mpbench.data.synthetic.calibration import (
    cv_errors,
    heading_change_deg,
    render_calibration,
    scene_stats,
)
from mpbench.data.synthetic.scenes import make_scenes, settings_for
from mpbench.data.synthetic.world import build_world

DT, T_OBS, T = 0.1, 20, 50

SHARED = Path(__file__).resolve().parents[3].parent / "shared/data"
AV1_SAMPLE = SHARED / "argoverse1/av1-sample.tar.xz"
AV2_SCENARIOS = SHARED / "argoverse2/scenarios"


def scene(
    focal_xy: np.ndarray, others: int = 2, hole: bool = False, ts=None, t_obs: int = T_OBS
) -> Scene:
    """A focal track focal_xy (T, 2) and `others` still tracks, one with a hole if `hole`."""
    a, t = others + 1, len(focal_xy)
    xy = np.zeros((a, t, 2))
    xy[0] = focal_xy
    xy[1:] = np.arange(1, a)[:, None, None] * 10.0
    valid = np.ones((a, t), bool)
    if hole:
        valid[1, 10:13] = False
    xy[~valid] = np.nan
    return Scene(
        source="test",
        scene_id="t",
        city="SYN",
        xy=xy,
        valid=valid,
        t_obs=t_obs,
        track_ids=np.array([f"t{i}" for i in range(a)]),
        object_types=np.array(["AGENT"] + ["OTHERS"] * others),
        categories=np.full(a, NO_CATEGORY, np.int8),
        focal=0,
        av=-1,
        timestamps=np.arange(t) * DT if ts is None else ts,
        dt=DT,
    )


def straight(speed: float, t: int = T) -> np.ndarray:
    return np.stack([speed * DT * np.arange(t), np.zeros(t)], axis=1)


def test_constant_velocity_is_predicted_exactly():
    s = scene(straight(10.0))
    assert cv_errors(s) == pytest.approx((0.0, 0.0), abs=1e-9)
    st = scene_stats([s])
    assert st["speed_mean"] == pytest.approx(10.0) and st["speed_p90"] == pytest.approx(10.0)
    assert st["accel_median"] == pytest.approx(0.0, abs=1e-6)
    assert st["turning_share"] == 0 and st["moving_share"] == 1
    assert st["cv_ade"] == pytest.approx(0.0, abs=1e-9) and st["cv_scenes"] == 1


def test_constant_acceleration_errors():
    a = 2.0
    t = DT * np.arange(T)
    s = scene(np.stack([0.5 * a * t**2, np.zeros(T)], axis=1))
    # CV: mean observed velocity, from the last observed point, step by step.
    v = (0.5 * a * t[T_OBS - 1] ** 2) / (T_OBS - 1)
    k = np.arange(1, T - T_OBS + 1)
    err = np.abs(0.5 * a * t[T_OBS:] ** 2 - (0.5 * a * t[T_OBS - 1] ** 2 + v * k))
    ade, fde = cv_errors(s)
    assert ade == pytest.approx(err.mean()) and fde == pytest.approx(err[-1])
    assert scene_stats([s])["accel_median"] == pytest.approx(a)


def test_turning_and_still():
    theta = np.linspace(0, np.pi / 2, T)  # a quarter circle of radius 20 m
    arc = 20.0 * np.stack([np.sin(theta), 1 - np.cos(theta)], axis=1)
    # Each end's heading is its 10-step window's chord: 90 degrees less the windows' share.
    assert heading_change_deg(arc) == pytest.approx(90 * (T - 1 - 10) / (T - 1))
    assert np.isnan(heading_change_deg(np.zeros((T, 2))))
    assert np.isnan(heading_change_deg(straight(5.0, 10)))  # too short for two windows
    st = scene_stats([scene(arc), scene(straight(5.0)), scene(np.zeros((T, 2)))])
    assert st["turning_share"] == pytest.approx(1 / 3)
    assert st["moving_share"] == pytest.approx(2 / 3)


def test_agents_gaps_and_timing():
    ts = np.arange(T) * DT
    ts[30:] += 0.3  # one step of 0.4 s
    scenes = [scene(straight(5), 1), scene(straight(5), 4, hole=True), scene(straight(5), 9, ts=ts)]
    st = scene_stats(scenes)
    assert (st["agents_min"], st["agents_median"], st["agents_max"]) == (2, 5, 10)
    assert st["irregular_share"] == pytest.approx(1 / 3)
    assert st["hole_scene_share"] == pytest.approx(1 / 3)
    assert st["track_hole_share"] == pytest.approx(1 / 14)
    assert st["track_valid_share"] == pytest.approx(1 - 3 / 50 / 14)


def test_render():
    st = scene_stats([scene(straight(5.0))])
    other = scene_stats([scene(straight(8.0))])
    text = render_calibration(st, other)
    lines = text.splitlines()
    assert "synthetic" in lines[0] and "real AV1" in lines[0] and lines[1].startswith("|--")
    speeds = next(ln for ln in lines if ln.startswith("| focal speed, mean"))
    assert "5.00" in speeds and "8.00" in speeds
    assert render_calibration(st, None).count(" - ") >= len(lines) - 2
    assert "av2" in render_calibration(st, other, "av2").splitlines()[0]


@pytest.fixture(scope="module")
def real_stats():
    if not AV1_SAMPLE.exists():
        pytest.skip(f"the real Argoverse 1 sample is not at {AV1_SAMPLE}")
    return scene_stats(load_source(f"av1:{AV1_SAMPLE}").scenes)


@pytest.mark.shared
def test_synthetic_is_of_the_real_order_and_not_easier(real_stats):
    """The generator's defaults against the Argoverse 1 sample's statistics (on few scenes, so
    with loose bounds: `mpbench data info synthetic` has the full comparison)."""
    scenes = make_scenes(build_world(0), [(f"c{i}", (21, i), None) for i in range(96)])
    syn, real = scene_stats(scenes), real_stats
    for key in ("speed_mean", "speed_median", "accel_median", "agents_median"):
        assert 0.6 < syn[key] / real[key] < 1.6, key
    assert syn["cv_ade"] >= 0.9 * real["cv_ade"] and syn["cv_ade"] < 2 * real["cv_ade"]
    assert syn["cv_fde"] >= 0.9 * real["cv_fde"] and syn["cv_fde"] < 2 * real["cv_fde"]
    assert 0.03 < syn["turning_share"] < 0.3
    assert 0.05 < syn["irregular_share"] < 0.5


def test_rows_that_depend_on_the_length_are_compared_only_at_one_length():
    st = scene_stats([scene(straight(5.0))])
    assert st["lengths"] == "20+30"
    other = scene_stats([scene(straight(5.0, 110), t_obs=50)])
    assert other["lengths"] == "50+60"
    rows = {ln.split("|")[1].strip(): ln.split("|")[3].strip() for ln in
            render_calibration(st, other).splitlines()[2:]}  # fmt: skip
    assert rows["steps (observed + future)"] == "50+60"
    assert rows["focal speed, mean (m/s)"] == "5.00"  # per step: comparable
    assert rows["constant velocity FDE, focal (m)"] == "-"  # over 6 s, not 3 s: not compared
    assert rows["agents per scene, median"] == "-"
    same = render_calibration(st, scene_stats([scene(straight(8.0))]))
    assert " - " not in same.split("constant velocity ADE")[1]


@pytest.mark.shared
def test_av2_length_scenes_are_of_the_real_av2_order():
    """Scenes of Argoverse 2's length against the three real scenarios with futures in
    ../shared (few, so with loose bounds: `data info synthetic --task av2 --against av2:DIR`)."""
    if not AV2_SCENARIOS.is_dir():
        pytest.skip(f"no real Argoverse 2 scenarios at {AV2_SCENARIOS}")
    real = [s for s in load_source(f"av2:{AV2_SCENARIOS}").scenes if s.has_future]
    st = settings_for(50, 60)
    scenes = make_scenes(build_world(0), [(f"c{i}", (22, i), None) for i in range(64)], st)
    syn, ref = scene_stats(scenes), scene_stats(real)
    assert syn["lengths"] == ref["lengths"] == "50+60"
    for key in ("speed_median", "accel_median", "accel_p90", "agents_median", "track_valid_share"):
        assert 0.5 < syn[key] / ref[key] < 2, key
    for key in ("irregular_share", "hole_scene_share"):
        assert syn[key] == ref[key] == 0
