"""How good the map-based goal points are, and what they look like: `mpbench goals`.

Quality is the distance from the focal agent's true position at the end of the task's horizon
(future step 30, 3 s, for Argoverse 1's task; 60, 6 s, for Argoverse 2's; in its frame) to the
nearest goal point: mean, median and the share within 2 m (the
Argoverse miss threshold), over all scenes and split by whether the scene has a map; plus how
often each fallback of `mpbench.models.goals` served. `plot_scenes` draws scenes like the paper's
qualitative figures: drivable area, histories, the true future, the reachable circle, the goal
points and, optionally, predicted trajectories.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import asdict
from pathlib import Path

import numpy as np
from tabulate import tabulate

from mpbench.core.scene import Scene
from mpbench.core.task import DEFAULT_TASK, Task, resolve_task
from mpbench.models.goals import FALLBACKS, GoalResult, GoalSettings, _maps_for, goal_results

CHUNK = 1024  #: scenes whose maps and goal points are held at once

MISS_M = 2.0  #: "within" threshold, metres: the Argoverse miss threshold
_FALLBACK_NAMES = {
    "": "none (cone)",
    "wide_cone": "wide cone",
    "circle": "whole circle",
    "cv": "constant-velocity fill",
    "no_map": "no map: constant-velocity line",
}


def true_end(scene: Scene, task: Task = DEFAULT_TASK) -> np.ndarray | None:
    """(2,) the focal agent's position at future step `task.horizon` in its frame, or None where
    the scene has no such step or the agent was not observed there."""
    t = scene.t_obs + task.horizon - 1
    if t >= scene.xy.shape[1] or not scene.valid[scene.focal, t]:
        return None
    return scene.frame().to_local(scene.xy[scene.focal, t])


def _stats(d: np.ndarray) -> dict:
    if not len(d):
        return {"n": 0, "mean_m": float("nan"), "median_m": float("nan"), "within_2m": float("nan")}
    return {
        "n": len(d),
        "mean_m": float(d.mean()),
        "median_m": float(np.median(d)),
        "within_2m": float((d <= MISS_M).mean()),
    }


def goal_quality(
    scenes: list[Scene],
    maps=None,
    settings: GoalSettings | None = None,
    task: Task = DEFAULT_TASK,
) -> dict:
    """Goal-point quality on `scenes` for `task` (the goals' horizon and the true end point
    follow it); `maps` as for `mpbench.models.goals.goal_results`.

    Returns n scenes, with / without a map, without a true end point (not scored), stats
    ("all", "with_map", "without_map": n, mean_m, median_m, within_2m), the share of scenes per
    fallback, the share at the minimum radius, and the goal points' time per scene (maps are
    looked up before the clock starts). Scenes are taken CHUNK at a time, so a large split is
    reported in bounded memory.
    """
    from mpbench.data.dataset import chunks

    s = (settings or GoalSettings()).for_task(task)
    goal_s, fallbacks = 0.0, Counter()
    has_map, dist, at_min = [], [], []
    for chunk in chunks(scenes, CHUNK):  # a chunk's maps and goals are dropped once counted
        dmaps = _maps_for(chunk, maps)
        start = time.perf_counter()
        results: list[GoalResult] = goal_results(chunk, dmaps, s)
        goal_s += time.perf_counter() - start
        has_map += [m is not None for m in dmaps]
        for sc, r in zip(chunk, results, strict=True):
            end = true_end(sc, task)
            dist.append(np.nan if end is None else float(np.min(np.hypot(*(r.points - end).T))))
            at_min.append(r.radius <= s.min_radius_m)
            fallbacks[r.fallback] += 1
    has_map, dist = np.array(has_map, bool), np.array(dist, np.float64)
    scored = ~np.isnan(dist)
    n = len(scenes)
    return {
        "scenes": n,
        "with_map": int(has_map.sum()),
        "without_map": int((~has_map).sum()),
        "unscored": int((~scored).sum()),
        "all": _stats(dist[scored]),
        "with_map_stats": _stats(dist[scored & has_map]),
        "without_map_stats": _stats(dist[scored & ~has_map]),
        "fallbacks": {f: fallbacks.get(f, 0) / n if n else 0.0 for f in FALLBACKS},
        "min_radius_share": float(np.mean(at_min)) if n else 0.0,
        "ms_per_scene": 1e3 * goal_s / n if n else 0.0,
        "settings": asdict(s),
        "task": task.to_json(),
    }


def render_goal_quality(q: dict, header: list[tuple[str, str]] = ()) -> str:
    """The quality dict as GitHub Markdown tables: a summary, the distances, the fallbacks."""
    st, task = q["settings"], Task.from_json(q["task"])
    rows = [
        ("task", task.caption()),
        *header,
        ("scenes", f"{q['scenes']:,}"),
        ("with a map", f"{q['with_map']:,}"),
        ("without a map", f"{q['without_map']:,}"),
        (f"not scored (no future step {task.horizon})", f"{q['unscored']:,}"),
        (
            "settings",
            f"n_goals={st['n_goals']}, λ={st['forgetting']:g}, r={st['n_samples']}, "
            f"cone=±{st['cone_deg']:g}°, min radius={st['min_radius_m']:g} m, "
            f"a={st['accel_mps2']:g} m/s²",
        ),
        ("goal points, ms per scene", f"{q['ms_per_scene']:.3f}"),
        ("scenes at the minimum radius", f"{q['min_radius_share']:.1%}"),
    ]
    out = tabulate(rows, headers=["", "value"], tablefmt="github")
    dist = []
    for key, name in (
        ("all", "all"),
        ("with_map_stats", "with a map"),
        ("without_map_stats", "without"),
    ):
        d = q[key]
        if d["n"]:
            dist.append((name, d["n"], d["mean_m"], d["median_m"], f"{d['within_2m']:.1%}"))
    out += (
        f"\n\nDistance from the true end point ({task.seconds[1]:g} s) to the nearest goal "
        "point:\n\n"
    )
    out += tabulate(
        dist,
        headers=["scenes", "n", "mean (m)", "median (m)", f"within {MISS_M:g} m"],
        tablefmt="github",
        floatfmt=".2f",
    )
    fb = [
        (_FALLBACK_NAMES[f], f"{share:.1%} ({round(share * q['scenes']):,})")
        for f, share in q["fallbacks"].items()
        if share
    ]
    out += "\n\nFallbacks:\n\n" + tabulate(
        fb, headers=["goal points from", "scenes"], tablefmt="github"
    )
    return out + "\n"


def _pick(dmaps: list, n: int) -> list[int]:
    """n scene indices spread evenly over the scenes with a map (over all if none has one)."""
    pool = [i for i, m in enumerate(dmaps) if m is not None] or list(range(len(dmaps)))
    if len(pool) <= n:
        return pool
    return [pool[int(k)] for k in np.linspace(0, len(pool) - 1, n).round()]


def plot_scenes(
    scenes: list[Scene],
    maps,
    out_png: str | Path,
    predictions=None,
    n: int = 4,
    settings: GoalSettings | None = None,
    indices: list[int] | None = None,
    prediction_label: str = "prediction",
    task: Task = DEFAULT_TASK,
) -> list[int]:
    """Draw `n` scenes (or those at `indices`) side by side in their focal agents' frames.

    Each panel: the drivable area (grey), the other agents' histories, the focal history (blue)
    and true future (green), the reachable circle and cone, the goal points (purple) and, given
    `predictions` (a `Prediction` or a (S, K, horizon, 2) city-frame array for `scenes`), the
    predicted trajectories (orange); goals and the true end follow `task`. Returns the indices
    drawn.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = (settings or GoalSettings()).for_task(task)
    dmaps = _maps_for(scenes, maps)
    idx = list(indices) if indices is not None else _pick(dmaps, n)
    results = goal_results([scenes[i] for i in idx], [dmaps[i] for i in idx], s)
    trajs = getattr(predictions, "trajectories", predictions)
    cols = max(1, min(len(idx), 4))
    rows = max(1, -(-len(idx) // cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.2 * rows), squeeze=False)
    for ax in axes.flat[len(idx) :]:
        ax.axis("off")
    for ax, i, res in zip(axes.flat, idx, results, strict=False):
        sc, dmap, frame = scenes[i], dmaps[i], scenes[i].frame()
        end = true_end(sc, task)
        half = 1.15 * max(res.radius, np.abs(end).max() if end is not None else 0.0, 10.0)
        if dmap is not None:  # resample the raster on a grid in the agent frame
            step = max(dmap.resolution / 2, half / 400)
            g = np.arange(-half, half, step) + step / 2
            gx, gy = np.meshgrid(g, g)
            img = dmap.contains(frame.to_city(np.stack([gx, gy], -1)))
            ext = (-half, half, -half, half)
            ax.imshow(img, origin="lower", extent=ext, cmap="Greys", vmin=0, vmax=2.5)
        for a in range(sc.n_agents):
            if a == sc.focal:
                continue
            p = frame.to_local(sc.xy_obs[a][sc.valid_obs[a]])
            if len(p):
                ax.plot(p[:, 0], p[:, 1], "-", color="0.45", lw=1)
                ax.plot(p[-1, 0], p[-1, 1], "s", color="0.45", ms=3)
        f = sc.focal
        hist = frame.to_local(sc.xy_obs[f][sc.valid_obs[f]])
        ax.plot(hist[:, 0], hist[:, 1], ".-", color="tab:blue", ms=3, lw=1.5, label="history")
        fut = frame.to_local(sc.xy_fut[f][sc.valid_fut[f]])
        if len(fut):
            ax.plot(fut[:, 0], fut[:, 1], ".-", color="tab:green", ms=3, lw=1.5, label="future")
        if trajs is not None:
            for k, tr in enumerate(np.asarray(trajs)[i]):
                p = frame.to_local(tr)
                ax.plot(p[:, 0], p[:, 1], "-", color="tab:orange", lw=1.2,
                        label=prediction_label if k == 0 else None)  # fmt: skip
        ang = np.linspace(0, 2 * np.pi, 181)
        ax.plot(res.radius * np.cos(ang), res.radius * np.sin(ang), ":", color="purple", lw=1)
        for side in (-1, 1):
            a = res.heading + side * np.deg2rad(s.cone_deg)
            ax.plot([0, res.radius * np.cos(a)], [0, res.radius * np.sin(a)], ":", color="purple")
        pts = res.points
        ax.scatter(pts[:, 0], pts[:, 1], s=14, color="purple", zorder=5, label="goal points")
        ax.plot(0, 0, "*", color="tab:blue", ms=10, zorder=6)
        ax.set_xlim(-half, half)
        ax.set_ylim(-half, half)
        ax.set_aspect("equal")
        note = res.fallback or "cone"
        ax.set_title(f"{sc.scene_id}  v={res.speed:.1f} m/s  [{note}]", fontsize=8)
        ax.tick_params(labelsize=7)
    axes.flat[0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return idx


def run_goals(
    source: str,
    map_spec: str,
    split: str = "val",
    png: Path | None = None,
    settings: GoalSettings | None = None,
    load_options=None,
) -> str:
    """`mpbench goals`: load, measure, render for the task of `load_options` (None: the
    source's own); write the PNG of four scenes with a map (with the constant-velocity
    extrapolation of the smoothed heading and speed as the prediction) if asked."""
    from mpbench.data.sources import load_source
    from mpbench.maps.provider import open_maps

    task = resolve_task(getattr(load_options, "task", None), source)
    settings = (settings or GoalSettings()).for_task(task)
    scenes = load_source(source, split, load_options).scenes
    start = time.perf_counter()
    dmaps = _maps_for(scenes, open_maps(map_spec))
    lookup_ms = 1e3 * (time.perf_counter() - start) / max(len(scenes), 1)
    q = goal_quality(scenes, dmaps, settings, task)
    header = [("source", source), ("map", map_spec), ("split", split)]
    header.append(("map lookup, ms per scene", f"{lookup_ms:.3f}"))
    out = render_goal_quality(q, header)
    if png is not None and scenes:
        idx = _pick(dmaps, 4)
        sub, sub_maps = [scenes[i] for i in idx], [dmaps[i] for i in idx]
        steps = np.arange(1, task.horizon + 1)
        pred = np.stack(
            [
                sc.frame().to_city(
                    np.outer(r.speed * sc.dt * steps, [np.cos(r.heading), np.sin(r.heading)])
                )
                for sc, r in zip(sub, goal_results(sub, sub_maps, settings), strict=True)
            ]
        )[:, None]
        plot_scenes(sub, sub_maps, png, pred, settings=settings, prediction_label="const. vel.",
                    task=task)  # fmt: skip
        out += f"\nwrote {png}\n"
    return out
