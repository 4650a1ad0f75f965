"""Map lanes as the lane-reading references (GOHOME, CtsConv) take them: lanelets.

A lanelet is a piece of a lane centre line of up to `points` points `spacing_m` apart, in the
focal frame; consecutive lanelets of one line share their joining point. Each point carries 4
values (`LANE_FEATURES`): x, y (metres) and the unit direction of the line there. The lanelets
within `radius_m` (a square) of the focal agent are kept, the `max_lanes` nearest if more.
`lanes` (B, L, points, 4) float32 with `lane_mask` (B, L, points) bool (False past a lanelet's
end and on padding lanelets of a batch). Maps without centre lines (OpenStreetMap roads are
centre lines; Argoverse 1 rasters have none) give no lanelets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mpbench.core.scene import AgentFrame
from mpbench.maps.polyline import resample
from mpbench.maps.raster import DrivableMap
from mpbench.models.features import example_lane_layout

LANE_FEATURES = ("x", "y", "dir_x", "dir_y")


@dataclass(frozen=True)
class LaneSettings:
    points: int = 10
    spacing_m: float = 2.0
    radius_m: float = 50.0
    max_lanes: int = 128


def lanelets(m: DrivableMap | None, frame: AgentFrame, cfg: LaneSettings) -> np.ndarray:
    """Lanelets of one scene: (L, points, 4) float32, zeros past each one's end."""
    out: list[np.ndarray] = []
    if m is not None:
        for line in m.crop(frame.origin, cfg.radius_m).centerlines:
            pts = resample(frame.to_local(line), cfg.spacing_m)
            for lo in range(0, max(len(pts) - 1, 1), cfg.points - 1):
                piece = pts[lo : lo + cfg.points]
                if len(piece) >= 2:
                    out.append(piece)
    if len(out) > cfg.max_lanes:
        near = [np.hypot(p[:, 0], p[:, 1]).min() for p in out]
        out = [out[i] for i in np.argsort(near, kind="stable")[: cfg.max_lanes]]
    lanes = np.zeros((len(out), cfg.points, len(LANE_FEATURES)), np.float32)
    for i, p in enumerate(out):
        d = np.diff(p, axis=0)
        d = np.concatenate([d, d[-1:]])
        norm = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-6)[:, None]
        lanes[i, : len(p), :2], lanes[i, : len(p), 2:] = p, d / norm
    return lanes


def lane_mask(lanes: np.ndarray) -> np.ndarray:
    """Real lane points: those with a direction (a unit vector; padding is all zero)."""
    return np.abs(lanes[..., 2:4]).sum(axis=-1) > 0


def batch_lanes(per_scene: list[np.ndarray], points: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-scene lanelets (L_b, points, 4) -> (B, max L_b, points, 4) and their point mask."""
    n = max((len(x) for x in per_scene), default=0)
    out = np.zeros((len(per_scene), n, points, len(LANE_FEATURES)), np.float32)
    for i, x in enumerate(per_scene):
        out[i, : len(x)] = x
    return out, lane_mask(out)


def example_lanes(n_lanes: int, cfg: LaneSettings) -> tuple[np.ndarray, np.ndarray]:
    """(1, n_lanes, points, 4) lanelets and their mask of the made-up scene: straight lanes
    along +x (`features.example_lane_layout`)."""
    if n_lanes < 0:
        raise ValueError(f"n_polylines must be at least 0, got {n_lanes}")
    x0, y = example_lane_layout(n_lanes, (cfg.points - 1) * cfg.spacing_m)
    lanes = np.zeros((n_lanes, cfg.points, len(LANE_FEATURES)), np.float32)
    lanes[..., 0] = x0[:, None] + cfg.spacing_m * np.arange(cfg.points)
    lanes[..., 1] = y[:, None]
    lanes[..., 2] = 1.0
    return lanes[None], lane_mask(lanes[None])
