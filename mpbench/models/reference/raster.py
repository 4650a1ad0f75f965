"""Rasters of a scene in its focal agent's frame: the map in numpy (`map_raster`), the agents
in the module (`AgentRaster`).

The grid is `px` x `px` pixels of `extent_m / px` metres, centred on the focal agent's last
observed position, +x (its heading) to the right, +y up: pixel (row i, column j) has its centre
at x = (j + 0.5 - px / 2) res, y = (px / 2 - i - 0.5) res.

Map layers (`MAP_LAYERS`, a model takes the first few): drivable area; its boundary (drivable
pixels with a non-drivable 4-neighbour); lane centre lines (their points every half pixel), and
the centre lines' direction as cos and sin of its angle in the focal frame. The map rendering is
preprocessing in `encode` (numpy), not part of the module, as the published counts treat it.

Agents are drawn by the module from `traj`, so their count is an input axis the profilers see:
per observed step, the focal agent and the others in two planes, each agent a square of
`square_px` pixels around its position (a car-sized box: the data has no extents or headings),
valid steps only. Drawing is a scatter-add of ones (`index_put` with accumulate, clamped to 1)
and a max-pool for the squares: no multiply-adds, free by the counting convention.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor, nn

from mpbench.core.scene import AgentFrame
from mpbench.maps.raster import DrivableMap

MAP_LAYERS = ("drivable", "boundary", "centerline", "heading_cos", "heading_sin")
#: Side of the square an agent is drawn as, metres.
AGENT_BOX_M = 4.5
VALID, FOCAL = 4, 5  #: channels of `traj` (`mpbench.models.features.CHANNELS`)


def pixel_centres(px: int, extent_m: float) -> np.ndarray:
    """(px, px, 2) float64: each pixel's centre in the focal frame, metres."""
    res = extent_m / px
    c = (np.arange(px) + 0.5 - px / 2) * res
    return np.stack(np.meshgrid(c, -c, indexing="xy"), axis=-1)


def _centre_line_layers(m: DrivableMap, frame: AgentFrame, px: int, extent_m: float) -> np.ndarray:
    """(3, px, px): centre-line presence, cos and sin of its direction."""
    res = extent_m / px
    out = np.zeros((3, px, px), np.float32)
    for line in m.crop(frame.origin, extent_m * math.sqrt(0.5)).centerlines:
        local = frame.to_local(line)
        seg = np.diff(local, axis=0)
        length = np.hypot(seg[:, 0], seg[:, 1])
        steps = np.maximum(np.ceil(length / (0.5 * res)).astype(int), 1)
        t = np.concatenate([np.arange(n) / n for n in steps])
        k = np.repeat(np.arange(len(seg)), steps)
        pts = local[k] + t[:, None] * seg[k]
        angle = np.arctan2(seg[k, 1], seg[k, 0])
        col = np.floor(pts[:, 0] / res + px / 2).astype(int)
        row = np.floor(px / 2 - pts[:, 1] / res).astype(int)
        on = (col >= 0) & (col < px) & (row >= 0) & (row < px)
        out[0, row[on], col[on]] = 1.0
        out[1, row[on], col[on]] = np.cos(angle[on])
        out[2, row[on], col[on]] = np.sin(angle[on])
    return out


def map_raster(
    m: DrivableMap | None, frame: AgentFrame, px: int, extent_m: float, layers: int
) -> np.ndarray:
    """The first `layers` of MAP_LAYERS for one scene: (layers, px, px) float32; zeros where
    there is no map."""
    out = np.zeros((len(MAP_LAYERS), px, px), np.float32)
    if m is not None:
        city = frame.to_city(pixel_centres(px, extent_m).reshape(-1, 2))
        drivable = m.contains(city).reshape(px, px)
        inner = drivable.copy()
        inner[1:] &= drivable[:-1]
        inner[:-1] &= drivable[1:]
        inner[:, 1:] &= drivable[:, :-1]
        inner[:, :-1] &= drivable[:, 1:]
        out[0], out[1] = drivable, drivable & ~inner
        if layers > 2:
            out[2:] = _centre_line_layers(m, frame, px, extent_m)
    return out[:layers]


#: Half the width of the example scene's drivable band along the heading, metres.
EXAMPLE_HALF_WIDTH_M = 8.0


def example_map_raster(px: int, extent_m: float, layers: int) -> np.ndarray:
    """The first `layers` of MAP_LAYERS of the made-up scene: (1, layers, px, px), a drivable
    band 16 m wide along the heading with its edges, a centre line on its axis along +x."""
    y = pixel_centres(px, extent_m)[..., 1]
    out = np.zeros((1, len(MAP_LAYERS), px, px), np.float32)
    band = np.abs(y) < EXAMPLE_HALF_WIDTH_M
    out[0, 0] = band
    out[0, 1] = band & (np.abs(y) >= EXAMPLE_HALF_WIDTH_M - extent_m / px)
    out[0, 2] = out[0, 3] = np.abs(y) < extent_m / px / 2
    return out[:, :layers]


def square_pixels(px: int, extent_m: float) -> int:
    """Side (odd, at least 1) of an agent's square in pixels."""
    side = max(1, round(AGENT_BOX_M * px / extent_m))
    return side if side % 2 else side + 1


class AgentRaster(nn.Module):
    """forward(traj (B, A, T, 6), agent_mask (B, A)) -> (B, 2, T, px, px) float32: per step,
    the focal agent (plane 0) and the others (plane 1), 1 where one is, else 0."""

    def __init__(self, px: int, extent_m: float):
        super().__init__()
        self.px, self.res = px, extent_m / px
        self.square = square_pixels(px, extent_m)

    def forward(self, traj: Tensor, agent_mask: Tensor) -> Tensor:
        b, _a, t, _ = traj.shape
        px = self.px
        col = torch.floor(traj[..., 0] / self.res + px / 2)
        row = torch.floor(px / 2 - traj[..., 1] / self.res)
        on = (col >= 0) & (col < px) & (row >= 0) & (row < px)
        on = on & (traj[..., VALID] > 0.5) & agent_mask[:, :, None]
        plane = (traj[..., FOCAL] < 0.5).long()  # 0 focal, 1 others
        scene = torch.arange(b, device=traj.device).view(b, 1, 1)
        step = torch.arange(t, device=traj.device).view(1, 1, t)
        cell = row.clamp(0, px - 1).long() * px + col.clamp(0, px - 1).long()
        index = ((scene * 2 + plane) * t + step) * (px * px) + cell
        flat = torch.zeros(b * 2 * t * px * px, dtype=traj.dtype, device=traj.device)
        flat = flat.index_put((index.reshape(-1),), on.to(traj.dtype).reshape(-1), accumulate=True)
        image = flat.view(b, 2 * t, px, px).clamp(max=1.0)
        if self.square > 1:
            image = nn.functional.max_pool2d(image, self.square, 1, self.square // 2)
        return image.view(b, 2, t, px, px)
