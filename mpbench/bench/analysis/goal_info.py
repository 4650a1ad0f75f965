"""Goal informativeness per dataset (experiments 1 and 3 of results/av1_goal_analysis/README.md).

For each scene of a split: the distance from the focal agent's true end point (3 s) to the
nearest of the 32 goal points of (a) the map (`--map` spec), (b) no map (the constant-velocity
line, the `no_map` fallback), (c) an all-drivable map (the same cone / circle / weighted
farthest-point sampling with every cell drivable: the goal geometry with no map information);
plus the share of the cone that the map marks drivable, whether the true end point is on the
map's drivable area, and the constant-velocity end point's error. It tells how much a goal set
knows about the future beyond what the observed track already gives. Writes a JSON of summaries
(and per-scene arrays with --per-scene) and prints the summaries.

    python -m mpbench.bench.analysis.goal_info --data SOURCE --map SPEC --split val \\
        --out FILE.json [--per-scene] [--only-covered SPEC]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from mpbench.core.atomic import atomic_write_text
from mpbench.core.paths import shown_json
from mpbench.core.task import DEFAULT_TASK
from mpbench.data.sources import load_source
from mpbench.maps.provider import open_maps
from mpbench.maps.raster import DrivableMap
from mpbench.models.goals import GoalResult, GoalSettings, goal_results
from mpbench.report.goals import true_end

#: Seconds to the true end point (`true_end` reads the default task's horizon).
HORIZON_S = DEFAULT_TASK.seconds[1]
#: Cell size (m) of the all-drivable map, and its margin (m) beyond the goal circle.
FLAT_RES_M = 0.5
FLAT_MARGIN_M = 2.0
#: Spacing (m) of the grid of points on which the cone's drivable share is measured.
CONE_STEP_M = 1.0
#: Distance summaries: percentiles after the median, and "within D m" shares.
PERCENTILES = (25, 75, 90)
WITHIN_M = (1, 2, 4)
#: The three goal sets compared, by their per-scene key.
GOAL_SETS = ("map", "cv_line", "flat")
#: Per-scene measures, in the order they are written.
PER_SCENE_KEYS = (*GOAL_SETS, "cv_end", "cone_share", "end_on_map", "end_dist", "speed", "has_map")


def all_drivable(scene, radius: float, res: float = FLAT_RES_M) -> DrivableMap:
    """A map with every cell drivable over the goal circle of `radius` around the agent."""
    o = scene.frame().origin
    r = radius + FLAT_MARGIN_M
    m = DrivableMap.empty(scene.city, (o[0] - r, o[1] - r, o[0] + r, o[1] + r), res)
    m.raster[:] = True
    return m


def nearest(points: np.ndarray, end: np.ndarray) -> float:
    """Distance (m) from `end` to the nearest of `points`."""
    return float(np.min(np.hypot(*(points - end).T)))


def cone_share(scene, dmap, res_pt: GoalResult, s: GoalSettings, step=CONE_STEP_M) -> float:
    """Share of a regular grid (step m) of points in the circle and ±cone that is drivable."""
    if dmap is None:
        return float("nan")
    r = res_pt.radius
    g = np.arange(-r, r + step, step)
    gx, gy = np.meshgrid(g, g)
    z = (gx + 1j * gy).ravel()
    z = z[(np.abs(z) <= r) & (np.abs(z) > 0)]
    off = np.abs(np.angle(z * np.exp(-1j * res_pt.heading)))
    z = z[off <= np.deg2rad(s.cone_deg)]
    pts = scene.frame().to_city(np.stack([z.real, z.imag], -1))
    return float(dmap.contains(pts).mean())


def stats(d) -> dict:
    """Mean, median, percentiles and within-D shares of the distances `d`, NaNs left out."""
    d = np.asarray(d, float)
    d = d[~np.isnan(d)]
    if not len(d):
        return {"n": 0}
    out = {"n": len(d), "mean_m": float(d.mean()), "median_m": float(np.median(d))}
    out |= {f"p{p}_m": float(np.percentile(d, p)) for p in PERCENTILES}
    return out | {f"within_{w}m": float((d <= w).mean()) for w in WITHIN_M}


def load(data: str, map_spec: str, split: str, only_covered: str | None):
    """The split's scenes that have a true end point (only those `only_covered` covers, if
    given), with each one's map (or None) and true end point."""
    scenes = load_source(data, split).scenes
    prov = open_maps(map_spec)
    if only_covered:
        cov = open_maps(only_covered)
        scenes = [sc for sc in scenes if cov.lookup(sc).map is not None]
    dmaps = [prov.lookup(sc).map for sc in scenes]
    ends = [true_end(sc) for sc in scenes]
    keep = [i for i, e in enumerate(ends) if e is not None]
    return [scenes[i] for i in keep], [dmaps[i] for i in keep], [ends[i] for i in keep]


def measure(scenes, dmaps, ends, s: GoalSettings) -> tuple[dict[str, list], list[str]]:
    """Per-scene measures (PER_SCENE_KEYS) and the map goal set's fallback per scene."""
    r_map = goal_results(scenes, dmaps, s)
    r_cv = goal_results(scenes, None, s)
    flat = [all_drivable(sc, r.radius) for sc, r in zip(scenes, r_cv, strict=True)]
    r_flat = goal_results(scenes, flat, s)
    per: dict[str, list] = {k: [] for k in PER_SCENE_KEYS}
    fallbacks = []
    for sc, dm, e, rm, rc, rf in zip(scenes, dmaps, ends, r_map, r_cv, r_flat, strict=True):
        per["map"].append(nearest(rm.points, e))
        per["cv_line"].append(nearest(rc.points, e))
        per["flat"].append(nearest(rf.points, e))
        cv_end = HORIZON_S * rc.speed * np.array([np.cos(rc.heading), np.sin(rc.heading)])
        per["cv_end"].append(float(np.hypot(*(cv_end - e))))
        per["cone_share"].append(cone_share(sc, dm, rc, s))
        per["end_on_map"].append(
            float(dm.contains(sc.frame().to_city(e[None]))[0]) if dm is not None else float("nan")
        )
        per["end_dist"].append(float(np.hypot(*e)))
        per["speed"].append(rc.speed)
        per["has_map"].append(dm is not None)
        fallbacks.append(rm.fallback)
    return per, fallbacks


def _paired(per: dict[str, np.ndarray], hm: np.ndarray) -> dict:
    """Over the scenes with a map: the median of map minus each other goal set's distance, then
    the share where the map goal is the closer (all None if no scene has a map)."""
    others = GOAL_SETS[1:]
    keys = [f"paired_map_minus_{k}_median_m" for k in others]
    keys += [f"map_closer_than_{k}_share" for k in others]
    if not hm.any():
        return dict.fromkeys(keys)
    m = per["map"]
    medians = [float(np.median((m - per[k])[hm])) for k in others]
    closer = [float((m < per[k])[hm].mean()) for k in others]
    return dict(zip(keys, medians + closer, strict=True))


def summarise(args: argparse.Namespace, dmaps, per, fallbacks, s: GoalSettings) -> dict:
    """The JSON written: the arguments, the scenes counted, and the summaries of `per`."""
    p = {k: np.array(v) for k, v in per.items()}
    hm = p["has_map"].astype(bool)
    return {
        "data": args.data,
        "map": args.map,
        "split": args.split,
        "only_covered": args.only_covered,
        "scenes": len(hm),
        "with_map": int(hm.sum()),
        "map_sources": sorted({m.source for m in dmaps if m is not None}),
        "map_resolution_m": sorted({round(m.resolution, 3) for m in dmaps if m is not None}),
        "settings": vars(s),
        "fallbacks": {f: fallbacks.count(f) for f in sorted(set(fallbacks))},
        "nearest_goal": {k: stats(p[k]) for k in GOAL_SETS},
        "nearest_goal_with_map": {k: stats(p[k][hm]) for k in GOAL_SETS},
        "cv_end_error": stats(p["cv_end"]),
        "cone_drivable_share": stats(p["cone_share"]),
        "end_on_map_share": float(np.nanmean(p["end_on_map"])) if hm.any() else None,
        **_paired(p, hm),
        "end_dist_median_m": float(np.median(p["end_dist"])),
        "speed_median_mps": float(np.median(p["speed"])),
    }


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog="python -m mpbench.bench.analysis.goal_info", description=__doc__.splitlines()[0]
    )
    ap.add_argument("--data", required=True, help="source spec, e.g. synthetic or av1:PATH")
    ap.add_argument("--map", required=True, help="map spec, e.g. auto, none or osm:DIR")
    ap.add_argument("--split", default="val")
    ap.add_argument("--only-covered", help="keep only scenes this map spec covers")
    ap.add_argument("--out", required=True, type=Path, help="the JSON file written")
    ap.add_argument("--per-scene", action="store_true", help="also write the per-scene arrays")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    s = GoalSettings()
    scenes, dmaps, ends = load(a.data, a.map, a.split, a.only_covered)
    per, fallbacks = measure(scenes, dmaps, ends, s)
    out = summarise(a, dmaps, per, fallbacks, s)
    if a.per_scene:
        out["per_scene"] = {k: [float(x) for x in v] for k, v in per.items()}
        out["per_scene"]["scene_id"] = [sc.scene_id for sc in scenes]
    out = shown_json(out)
    atomic_write_text(a.out, json.dumps(out, indent=1))
    print(
        json.dumps({k: v for k, v in out.items() if k not in ("per_scene", "settings")}, indent=1)
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
