"""How far the true 3 s end point leaves the smoothed-heading line, per dataset (README.md,
experiment 1): lateral offset from the line, angle off the heading, along-track error of the
constant-velocity end point. Prints one JSON line.

  python future_stats.py SOURCE [SPLIT]
"""

import json
import sys

import numpy as np

from mpbench.data.sources import load_source
from mpbench.goal_report import true_end
from mpbench.goals import goal_results

src, split = sys.argv[1], (sys.argv[2] if len(sys.argv) > 2 else "val")
scenes = [s for s in load_source(src, split).scenes if true_end(s) is not None]
res = goal_results(scenes, None)
e = np.stack([true_end(s) for s in scenes])
h = np.array([r.heading for r in res])
v = np.array([r.speed for r in res])
c, s_ = np.cos(h), np.sin(h)
along = e[:, 0] * c + e[:, 1] * s_
lat = -e[:, 0] * s_ + e[:, 1] * c
moving = np.hypot(*e.T) > 5
ang = np.degrees(np.abs(np.arctan2(lat, along)))
out = {
    "source": src,
    "split": split,
    "n": len(scenes),
    "moving_over_5m": float(moving.mean()),
    "lateral_abs_median_m": float(np.median(np.abs(lat))),
    "lateral_over_2m": float((np.abs(lat) > 2).mean()),
    "lateral_over_4m": float((np.abs(lat) > 4).mean()),
    "angle_over_15deg_of_moving": float((ang[moving] > 15).mean()),
    "angle_over_30deg_of_moving": float((ang[moving] > 30).mean()),
    "along_err_abs_median_m": float(np.median(np.abs(along - 3 * v))),
    "along_err_over_2m": float((np.abs(along - 3 * v) > 2).mean()),
    "speed_median_mps": float(np.median(v)),
    "stopped_share_speed_under_1": float((v < 1).mean()),
}
print(json.dumps(out))
