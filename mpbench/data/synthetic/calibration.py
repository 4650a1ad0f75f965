"""Calibration of the synthetic world against real data: the same statistics on both.

`scene_stats` summarises what makes forecasting hard (how fast and how erratically focal agents
move, how often they turn, how crowded and how gappy the scenes are, and how far the constant-
velocity baseline is off), so the synthetic column can be checked to be of the real one's order
and not easier. Every statistic is defined in `scene_stats`'s docstring. Most depend on how long
the scenes are (a track seen for 2 s of 5 is seen for more of 11 s): those are compared only
between scenes of the same length, and shown as "-" beside a reference of another.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from tabulate import tabulate

from mpbench.core.scene import Scene
from mpbench.data.synthetic import libm

#: The real Argoverse 1 sample beside a checkout (the project's ../shared), the default reference.
REAL_SAMPLE = Path(__file__).resolve().parents[4] / "shared/data/argoverse1/av1-sample.tar.xz"

#: A focal agent turns when its heading changes by more than this over the scene, degrees.
TURN_DEG = 30.0
#: Steps at each end over which a heading is taken: a displacement, robust to tracking noise.
HEADING_WINDOW = 10
#: Displacement over HEADING_WINDOW below which a heading is unknown (the agent is near still), m.
HEADING_MIN_M = 2.0
#: The focal agent is "moving" when its mean speed over the scene exceeds this, m/s.
MOVING_MS = 1.0


def _focal_motion(s: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Speeds (S,) m/s and acceleration magnitudes (S-1,) m/s² between consecutive valid points
    of the focal agent, timed by the scene's timestamps (so gaps in time count as they are)."""
    keep = s.valid[s.focal]
    xy, t = s.xy[s.focal][keep], s.timestamps[keep]
    if len(t) < 3:
        return np.zeros(0), np.zeros(0)
    dt = np.diff(t)
    vel = np.diff(xy, axis=0) / dt[:, None]
    speed = np.hypot(vel[:, 0], vel[:, 1])
    t_mid = (t[1:] + t[:-1]) / 2
    acc = np.diff(vel, axis=0) / np.diff(t_mid)[:, None]
    return speed, np.hypot(acc[:, 0], acc[:, 1])


def heading_change_deg(xy: np.ndarray) -> float:
    """|heading at the end - heading at the start| in degrees, wrapped to [0, 180], of a track
    xy (T, 2) valid at every step; NaN when the agent moves less than HEADING_MIN_M in a window
    or the track is no longer than one."""
    w = HEADING_WINDOW
    if len(xy) <= w:
        return float("nan")
    d0, d1 = xy[w] - xy[0], xy[-1] - xy[-1 - w]
    if min(np.hypot(*d0), np.hypot(*d1)) < HEADING_MIN_M:
        return float("nan")
    a = libm.arctan2(d1[1], d1[0]) - libm.arctan2(d0[1], d0[0])
    return float(abs(np.degrees((a + np.pi) % (2 * np.pi) - np.pi)))


def cv_errors(s: Scene) -> tuple[float, float] | None:
    """The constant-velocity baseline's (ADE, FDE) in metres on the focal agent, or None.

    As Argoverse's baseline: the mean velocity over the observed steps (first to last observed
    position, per step), extrapolated step by step from the last observed position over the
    future; ADE is the mean L2 error over the future steps, FDE the error at the last. None when
    the focal agent is not valid at its first and last observed and every future step.
    """
    f = s.focal
    if not s.has_future or not (s.valid[f, 0] and s.valid[f, s.t_obs - 1]):
        return None
    if not s.valid_fut[f].all():
        return None
    obs = s.xy_obs[f]
    v = (obs[-1] - obs[0]) / (s.t_obs - 1)
    pred = obs[-1] + v * np.arange(1, s.t_fut + 1)[:, None]
    err = np.hypot(*(pred - s.xy_fut[f]).T)
    return float(err.mean()), float(err[-1])


def _has_hole(valid: np.ndarray) -> np.ndarray:
    """(A,) bool: the track is missing at a step between two steps where it is observed."""
    idx = np.arange(valid.shape[1])
    first = np.where(valid.any(1), np.argmax(valid, 1), 0)
    last = np.where(valid.any(1), valid.shape[1] - 1 - np.argmax(valid[:, ::-1], 1), -1)
    span = (idx >= first[:, None]) & (idx <= last[:, None])
    return (span & ~valid).any(1)


def scene_stats(scenes: list[Scene]) -> dict:
    """Statistics of `scenes` (keys as in `render_calibration`), all of the focal agent unless said.

    - speed_*: m/s, over every pair of consecutive valid points of every focal track (pooled):
      mean, median, 90th percentile. accel_*: m/s², the magnitude of the change of that velocity
      between consecutive pairs, median and 90th percentile (tracking noise shows up here).
    - moving_share: focal agents whose mean speed exceeds MOVING_MS.
    - turning_share: focal agents whose heading changes by more than TURN_DEG over the scene,
      heading = direction of the displacement over the first and over the last HEADING_WINDOW
      steps; an agent too slow for a heading (HEADING_MIN_M) counts as not turning.
    - agents_min / agents_median / agents_max: tracks per scene.
    - irregular_share: scenes with irregular timing (`Scene.timing.irregular`: a time step more
      than 50 % off the nominal one); hole_scene_share: scenes where some track has a hole (a
      missing step between two observed ones); track_hole_share: non-focal tracks with a hole;
      track_valid_share: the mean share of steps a non-focal track is observed.
    - cv_ade / cv_fde: metres, the constant-velocity baseline on the focal agent (`cv_errors`),
      averaged over the scenes that have a fully observed future.
    - lengths: the scenes' observed + future steps ("20+30"), distinct values joined by ", ", of
      the scenes with a future (of all, if none has one).
    """
    if not scenes:
        raise ValueError("no scenes to compute statistics on")
    speeds, accels, mean_speed, turns, cv, agents = [], [], [], [], [], []
    irregular = holes = 0
    others_hole, others_valid = [], []
    for s in scenes:
        sp, ac = _focal_motion(s)
        speeds.append(sp)
        accels.append(ac)
        mean_speed.append(sp.mean() if len(sp) else 0.0)
        f = s.focal
        turns.append(heading_change_deg(s.xy[f]) if s.valid[f].all() else float("nan"))
        e = cv_errors(s)
        if e is not None:
            cv.append(e)
        agents.append(s.n_agents)
        irregular += s.timing.irregular
        hole = _has_hole(s.valid)
        holes += bool(hole.any())
        others = np.arange(s.n_agents) != f
        others_hole.append(hole[others])
        others_valid.append(s.valid[others].mean(1))
    sp, ac = np.concatenate(speeds), np.concatenate(accels)
    turn = np.asarray(turns)
    o_hole, o_valid = np.concatenate(others_hole), np.concatenate(others_valid)
    cv_arr = np.asarray(cv).reshape(-1, 2)
    n = len(scenes)
    nan = float("nan")
    with_future = [s for s in scenes if s.has_future] or scenes
    lengths = sorted({(s.t_obs, s.t_fut) for s in with_future})
    return {
        "scenes": n,
        "lengths": ", ".join(f"{o}+{f}" for o, f in lengths),
        "speed_mean": float(sp.mean()) if len(sp) else nan,
        "speed_median": float(np.median(sp)) if len(sp) else nan,
        "speed_p90": float(np.percentile(sp, 90)) if len(sp) else nan,
        "accel_median": float(np.median(ac)) if len(ac) else nan,
        "accel_p90": float(np.percentile(ac, 90)) if len(ac) else nan,
        "moving_share": float(np.mean(np.asarray(mean_speed) > MOVING_MS)),
        "turning_share": float(np.mean(np.nan_to_num(turn, nan=0.0) > TURN_DEG)),
        "agents_min": int(min(agents)),
        "agents_median": float(np.median(agents)),
        "agents_max": int(max(agents)),
        "irregular_share": irregular / n,
        "hole_scene_share": holes / n,
        "track_hole_share": float(o_hole.mean()) if len(o_hole) else nan,
        "track_valid_share": float(o_valid.mean()) if len(o_valid) else nan,
        "cv_scenes": len(cv_arr),
        "cv_ade": float(cv_arr[:, 0].mean()) if len(cv_arr) else nan,
        "cv_fde": float(cv_arr[:, 1].mean()) if len(cv_arr) else nan,
    }


#: (key, label, format) of each row of the calibration table.
ROWS = (
    ("scenes", "scenes", "{:,}"),
    ("lengths", "steps (observed + future)", "{}"),
    ("speed_mean", "focal speed, mean (m/s)", "{:.2f}"),
    ("speed_median", "focal speed, median (m/s)", "{:.2f}"),
    ("speed_p90", "focal speed, p90 (m/s)", "{:.2f}"),
    ("accel_median", "focal acceleration magnitude, median (m/s²)", "{:.2f}"),
    ("accel_p90", "focal acceleration magnitude, p90 (m/s²)", "{:.2f}"),
    ("moving_share", f"moving focal agents (mean speed > {MOVING_MS:g} m/s)", "{:.1%}"),
    ("turning_share", f"turning focal agents (heading change > {TURN_DEG:g}°)", "{:.1%}"),
    ("agents_min", "agents per scene, min", "{}"),
    ("agents_median", "agents per scene, median", "{:g}"),
    ("agents_max", "agents per scene, max", "{}"),
    ("irregular_share", "scenes with irregular timing", "{:.1%}"),
    ("hole_scene_share", "scenes with a track gap", "{:.1%}"),
    ("track_hole_share", "non-focal tracks with a gap", "{:.1%}"),
    ("track_valid_share", "non-focal tracks: share of steps observed", "{:.1%}"),
    ("cv_ade", "constant velocity ADE, focal (m)", "{:.2f}"),
    ("cv_fde", "constant velocity FDE, focal (m)", "{:.2f}"),
)


#: Rows whose statistics mean the same whatever the scenes' length (per step, or per agent).
ANY_LENGTH = frozenset(
    {"scenes", "lengths", "speed_mean", "speed_median", "speed_p90", "accel_median", "accel_p90"}
)


def _fmt(stats: dict | None, key: str, fmt: str) -> str:
    if stats is None or key not in stats:
        return "-"
    v = stats[key]
    return "-" if isinstance(v, float) and np.isnan(v) else fmt.format(v)


def same_length(a: dict, b: dict) -> bool:
    """Whether two `scene_stats` are of scenes of the same length (every row comparable)."""
    return a.get("lengths") == b.get("lengths")


def render_calibration(
    synthetic_stats: dict, real_stats: dict | None = None, real_name: str = "real AV1"
) -> str:
    """The two columns side by side as a GitHub markdown table ("-" where real data is absent,
    and, beside scenes of another length, in the rows that depend on it). Both are measured in
    the same run: no figure here is stored or reported."""
    if real_stats is not None and not same_length(synthetic_stats, real_stats):
        real_stats = {k: v for k, v in real_stats.items() if k in ANY_LENGTH}
    rows = [
        (label, _fmt(synthetic_stats, k, fmt), _fmt(real_stats, k, fmt)) for k, label, fmt in ROWS
    ]
    return tabulate(rows, headers=["", "synthetic", real_name], tablefmt="github")


def calibration_report(spec: str, scenes: list[Scene], against: str | None, options) -> str:
    """The calibration table of `scenes` (from source `spec`) beside the scenes of `against`
    (default: the real Argoverse 1 sample at REAL_SAMPLE, if present), both measured now."""
    from mpbench.data.sources import load_source

    if not scenes:
        return "Calibration: no scenes to compare."
    ours = scene_stats(scenes)
    against = against or (f"av1:{REAL_SAMPLE}" if REAL_SAMPLE.exists() else None)
    if against is None:
        note = f"no real sample at {REAL_SAMPLE}: pass --against av1:PATH for the real column"
        return f"Calibration ({note}):\n" + render_calibration(ours, None)
    ref = load_source(against, "all", options).scenes
    theirs = scene_stats(ref)
    head = f"Calibration: {spec} beside {against} ({len(ref):,} scenes), both measured now"
    if not same_length(ours, theirs):
        head += (
            f"; its scenes are {theirs['lengths']} steps, so the rows that depend on the length "
            f"are not compared (--against SOURCE of {ours['lengths']}-step scenes compares them)"
        )
    return head + ":\n" + render_calibration(ours, theirs, against.split(":")[0])
