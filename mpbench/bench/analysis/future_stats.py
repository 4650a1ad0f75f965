"""How far the true 3 s end point leaves the smoothed-heading line, per dataset (experiment 1 of
results/av1_goal_analysis/README.md): the lateral offset from the line, the angle off the
heading, the along-track error of the constant-velocity end point. Real futures that stay close
to the line leave the map little to add over goal points on the line. Prints one JSON line.

    python -m mpbench.bench.analysis.future_stats SOURCE [SPLIT]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from mpbench.core.paths import shown_json
from mpbench.core.task import DEFAULT_TASK
from mpbench.data.sources import load_source
from mpbench.models.goals import goal_results
from mpbench.report.goals import true_end

#: Seconds to the true end point (`true_end` reads the default task's horizon).
HORIZON_S = DEFAULT_TASK.seconds[1]
#: An agent whose end point lies farther than this (m) from its last position "moves".
MOVING_M = 5
#: Lateral offsets (m) and angles off the heading (degrees) whose exceeding shares are reported.
LATERAL_M = (2, 4)
ANGLE_DEG = (15, 30)
#: Along-track error (m) of the constant-velocity end point whose exceeding share is reported.
ALONG_ERR_M = 2
#: An agent slower than this (m/s) counts as stopped.
STOPPED_MPS = 1


def future_stats(source: str, split: str) -> dict:
    """The statistics of the split's scenes that have a true end point."""
    scenes = [s for s in load_source(source, split).scenes if true_end(s) is not None]
    res = goal_results(scenes, None)
    e = np.stack([true_end(s) for s in scenes])
    h = np.array([r.heading for r in res])
    v = np.array([r.speed for r in res])
    c, s_ = np.cos(h), np.sin(h)
    along = e[:, 0] * c + e[:, 1] * s_
    lat = -e[:, 0] * s_ + e[:, 1] * c
    moving = np.hypot(*e.T) > MOVING_M
    ang = np.degrees(np.abs(np.arctan2(lat, along)))
    along_err = np.abs(along - HORIZON_S * v)
    out = {"source": source, "split": split, "n": len(scenes)}
    out[f"moving_over_{MOVING_M}m"] = float(moving.mean())
    out["lateral_abs_median_m"] = float(np.median(np.abs(lat)))
    out |= {f"lateral_over_{m}m": float((np.abs(lat) > m).mean()) for m in LATERAL_M}
    out |= {f"angle_over_{d}deg_of_moving": float((ang[moving] > d).mean()) for d in ANGLE_DEG}
    out["along_err_abs_median_m"] = float(np.median(along_err))
    out[f"along_err_over_{ALONG_ERR_M}m"] = float((along_err > ALONG_ERR_M).mean())
    out["speed_median_mps"] = float(np.median(v))
    out[f"stopped_share_speed_under_{STOPPED_MPS}"] = float((v < STOPPED_MPS).mean())
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m mpbench.bench.analysis.future_stats", description=__doc__.splitlines()[0]
    )
    ap.add_argument("source", help="source spec, e.g. synthetic or av1:PATH")
    ap.add_argument("split", nargs="?", default="val")
    a = ap.parse_args(argv)
    print(json.dumps(shown_json(future_stats(a.source, a.split))))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
