"""Goal informativeness per dataset (experiments 1 and 3 of README.md).

For each scene of a split: distance from the focal agent's true end point (3 s) to the nearest of
the 32 goal points of (a) the map (`--map` spec), (b) no map (the constant-velocity line, the
`no_map` fallback), (c) an all-drivable map (the same cone / circle / weighted farthest-point
sampling with every cell drivable: the goal geometry with no map information), plus the share of
the cone that the map marks drivable, whether the true end point is on the map's drivable area,
and the constant-velocity end point's error. Writes a JSON of summaries (and per-scene arrays
with --per-scene). Uses mpbench's own functions only; no tracked file is changed.

  python goal_info.py --data SOURCE --map SPEC --split val --out FILE.json [--only-covered SPEC]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from mpbench.data.sources import load_source
from mpbench.goal_report import true_end
from mpbench.goals import GoalSettings, goal_results
from mpbench.maps.provider import open_maps
from mpbench.maps.raster import DrivableMap


def all_drivable(scene, radius, res=0.5):
    o = scene.frame().origin
    r = radius + 2.0
    m = DrivableMap.empty(scene.city, (o[0] - r, o[1] - r, o[0] + r, o[1] + r), res)
    m.raster[:] = True
    return m


def nearest(points, end):
    return float(np.min(np.hypot(*(points - end).T)))


def cone_share(scene, dmap, res_pt, s: GoalSettings, step=1.0):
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


def stats(d):
    d = np.asarray(d, float)
    d = d[~np.isnan(d)]
    if not len(d):
        return {"n": 0}
    return {
        "n": len(d),
        "mean_m": float(d.mean()),
        "median_m": float(np.median(d)),
        "p25_m": float(np.percentile(d, 25)),
        "p75_m": float(np.percentile(d, 75)),
        "p90_m": float(np.percentile(d, 90)),
        "within_1m": float((d <= 1).mean()),
        "within_2m": float((d <= 2).mean()),
        "within_4m": float((d <= 4).mean()),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True)
    ap.add_argument("--map", required=True)
    ap.add_argument("--split", default="val")
    ap.add_argument("--only-covered", help="keep only scenes this map spec covers")
    ap.add_argument("--out", required=True)
    ap.add_argument("--per-scene", action="store_true")
    a = ap.parse_args()
    s = GoalSettings()
    scenes = load_source(a.data, a.split).scenes
    prov = open_maps(a.map)
    if a.only_covered:
        cov = open_maps(a.only_covered)
        scenes = [sc for sc in scenes if cov.lookup(sc).map is not None]
    dmaps = [prov.lookup(sc).map for sc in scenes]
    ends = [true_end(sc) for sc in scenes]
    keep = [i for i, e in enumerate(ends) if e is not None]
    scenes = [scenes[i] for i in keep]
    dmaps = [dmaps[i] for i in keep]
    ends = [ends[i] for i in keep]
    r_map = goal_results(scenes, dmaps, s)
    r_cv = goal_results(scenes, None, s)
    flat = [all_drivable(sc, r.radius) for sc, r in zip(scenes, r_cv, strict=False)]
    r_flat = goal_results(scenes, flat, s)
    per = {
        k: []
        for k in (
            "map",
            "cv_line",
            "flat",
            "cv_end",
            "cone_share",
            "end_on_map",
            "end_dist",
            "speed",
            "has_map",
            "fallback",
        )
    }
    for sc, dm, e, rm, rc, rf in zip(scenes, dmaps, ends, r_map, r_cv, r_flat, strict=False):
        per["map"].append(nearest(rm.points, e))
        per["cv_line"].append(nearest(rc.points, e))
        per["flat"].append(nearest(rf.points, e))
        cv_end = 3.0 * rc.speed * np.array([np.cos(rc.heading), np.sin(rc.heading)])
        per["cv_end"].append(float(np.hypot(*(cv_end - e))))
        per["cone_share"].append(cone_share(sc, dm, rc, s))
        per["end_on_map"].append(
            float(dm.contains(sc.frame().to_city(e[None]))[0]) if dm is not None else float("nan")
        )
        per["end_dist"].append(float(np.hypot(*e)))
        per["speed"].append(rc.speed)
        per["has_map"].append(dm is not None)
        per["fallback"].append(rm.fallback)
    per_np = {k: np.array(v) for k, v in per.items() if k != "fallback"}
    hm = per_np["has_map"].astype(bool)
    res = {m.source for m in dmaps if m is not None}
    out = {
        "data": a.data,
        "map": a.map,
        "split": a.split,
        "only_covered": a.only_covered,
        "scenes": len(scenes),
        "with_map": int(hm.sum()),
        "map_sources": sorted(res),
        "map_resolution_m": sorted({round(m.resolution, 3) for m in dmaps if m is not None}),
        "settings": s.__dict__,
        "fallbacks": {f: per["fallback"].count(f) for f in set(per["fallback"])},
        "nearest_goal": {k: stats(per_np[k]) for k in ("map", "cv_line", "flat")},
        "nearest_goal_with_map": {k: stats(per_np[k][hm]) for k in ("map", "cv_line", "flat")},
        "cv_end_error": stats(per_np["cv_end"]),
        "cone_drivable_share": stats(per_np["cone_share"]),
        "end_on_map_share": float(np.nanmean(per_np["end_on_map"])) if hm.any() else None,
        "paired_map_minus_cv_line_median_m": float(
            np.median((per_np["map"] - per_np["cv_line"])[hm])
        )
        if hm.any()
        else None,
        "paired_map_minus_flat_median_m": float(np.median((per_np["map"] - per_np["flat"])[hm]))
        if hm.any()
        else None,
        "map_closer_than_cv_line_share": float((per_np["map"] < per_np["cv_line"])[hm].mean())
        if hm.any()
        else None,
        "map_closer_than_flat_share": float((per_np["map"] < per_np["flat"])[hm].mean())
        if hm.any()
        else None,
        "end_dist_median_m": float(np.median(per_np["end_dist"])),
        "speed_median_mps": float(np.median(per_np["speed"])),
    }
    if a.per_scene:
        out["per_scene"] = {k: [float(x) for x in v] for k, v in per_np.items()}
        out["per_scene"]["scene_id"] = [sc.scene_id for sc in scenes]
    with open(a.out, "w") as f:
        json.dump(out, f, indent=1)
    print(
        json.dumps({k: v for k, v in out.items() if k not in ("per_scene", "settings")}, indent=1)
    )


if __name__ == "__main__":
    main()
