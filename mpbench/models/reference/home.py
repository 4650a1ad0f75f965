"""HOME (Gilles et al. 2021, "HOME: Heatmap Output for future Motion Estimation"), `home`:
K = 6, input "Map + Traj.", random (untrained) weights, for cost only.

What the paper describes, and what is built:
- a rasterised context of 45 channels at Argoverse 1's task: 5 map channels (drivable area,
  lane boundaries, directed centre lines), the target agent's history (one channel per observed
  step, "a moving square") and the other agents' (one per step): here `raster.map_raster`'s five
  layers (drivable, its boundary, centre lines and their direction as cos / sin, numpy in
  `encode`) and `AgentRaster`'s two planes of t_obs steps (in the module), 224 x 224 pixels of
  0.5 m (112 m), 5 + 2 t_obs channels;
- a CNN encoder: five 3 x 3 convolutions with batch norm and ReLU (32, 64, 128, 256, 512
  channels), a 2 x 2 max-pool after each of the first four -> 14 x 14 x 512;
- agent histories (x, y, dx, dy, valid) through a 1D convolution and a UGRU (`HistoryEncoder`,
  64), the target's and the others' with their own weights; the target attends to every agent
  (4 heads, width 64); [target, interaction] (128) is tiled over the 14 x 14 map and
  concatenated to it;
- a decoder of four stride-2 3 x 3 transposed convolutions with batch norm and ReLU (256, 128,
  64, 32 channels) back to 224 x 224 and a 1 x 1 convolution to the heatmap's logits;
- MR-optimised sampling of 6 endpoints (`heatmap.greedy_endpoints`: the best pixel, then none
  within 2 m of it, six times) and a trajectory generator from each endpoint and the target's
  history (`heatmap.Completion`, with its own history encoder).

Deviations: layer widths, kernel sizes and the heatmap's extent are not given in the text this
was built from; they are mpbench's choices (a plain encoder-decoder of the described shape, the
output grid the input's). Lane boundaries are the drivable area's edge and the centre lines'
direction is two channels (cos, sin) where the paper encodes heading in HSV colour. The logits
of the 6 modes are the heatmap's at the sampled endpoints. The FDE-optimised (k-means)
sampling is not built.

`home`: 3,547,069 parameters at Argoverse 1's task. ONNX Runtime is not exact for it: the
endpoints are argmax picks over a near-flat random-weight heatmap, and the two runtimes'
rounding (~1e-7) sometimes flips the winning pixel; everything before the sampling agrees.

Published (GOHOME paper's comparison, quoted by the paper's Table 2; *reported*): 5.1 M
parameters, 4.80 GFLOPs, at a scene size not stated.
"""

from __future__ import annotations

import itertools
from typing import ClassVar

import torch
from torch import Tensor, nn

from mpbench.core.task import DEFAULT_TASK, Task
from mpbench.models.blocks import MultiHeadAttention
from mpbench.models.reference.base import RasterReferenceModel
from mpbench.models.reference.heatmap import Completion, HistoryEncoder, greedy_endpoints
from mpbench.models.reference.raster import MAP_LAYERS, AgentRaster, pixel_centres
from mpbench.models.registry import register_model

ENCODER_WIDTHS = (32, 64, 128, 256, 512)
DECODER_WIDTHS = (256, 128, 64, 32)
RASTER_PX, EXTENT_M = 224, 112.0
HEADS = 4


def conv_bn(c_in: int, c_out: int, transposed: bool = False) -> nn.Sequential:
    """3 x 3 convolution (stride-2 transposed: twice the size), batch norm, ReLU."""
    conv = (
        nn.ConvTranspose2d(c_in, c_out, 3, 2, 1, output_padding=1, bias=False)
        if transposed
        else nn.Conv2d(c_in, c_out, 3, padding=1, bias=False)
    )
    return nn.Sequential(conv, nn.BatchNorm2d(c_out), nn.ReLU())


class HomeNet(nn.Module):
    """forward(traj (B, A, T, 6), agent_mask (B, A), map_raster (B, 5, px, px)) ->
    (trajectories (B, 6, H, 2), logits (B, 6))."""

    def __init__(self, t_obs: int, horizon: int, px: int, extent_m: float, dim: int, modes: int):
        super().__init__()
        self.modes = modes
        self.agents = AgentRaster(px, extent_m)
        widths = (len(MAP_LAYERS) + 2 * t_obs, *ENCODER_WIDTHS)
        self.encoder = nn.ModuleList(conv_bn(a, b) for a, b in itertools.pairwise(widths))
        self.target, self.others = HistoryEncoder(dim), HistoryEncoder(dim)
        self.attention = MultiHeadAttention(dim, dim, dim, HEADS)
        widths = (ENCODER_WIDTHS[-1] + 2 * dim, *DECODER_WIDTHS)
        self.decoder = nn.Sequential(
            *(conv_bn(a, b, transposed=True) for a, b in itertools.pairwise(widths))
        )
        self.heatmap = nn.Conv2d(DECODER_WIDTHS[-1], 1, 1)
        self.register_buffer(
            "cells", torch.tensor(pixel_centres(px, extent_m), dtype=torch.float32).view(-1, 2)
        )
        self.history = HistoryEncoder(dim)
        self.completion = Completion(dim, horizon)

    def forward(self, traj: Tensor, agent_mask: Tensor, map_raster: Tensor):
        image = torch.cat([map_raster, self.agents(traj, agent_mask).flatten(1, 2)], dim=1)
        x = image
        for i, block in enumerate(self.encoder):
            x = block(x)
            if i < len(self.encoder) - 1:
                x = nn.functional.max_pool2d(x, 2)
        target = self.target(traj[:, 0])  # (B, dim)
        others = self.others(traj)  # (B, A, dim)
        social = self.attention(target[:, None], others, agent_mask)[:, 0]
        agent = torch.cat([target, social], dim=-1)[..., None, None]
        x = torch.cat([x, agent.expand(-1, -1, x.shape[2], x.shape[3])], dim=1)
        logits = self.heatmap(self.decoder(x)).flatten(1)  # (B, px * px)
        cells = self.cells.expand(logits.shape[0], -1, -1)
        ends, scores = greedy_endpoints(logits, cells, self.modes)
        return self.completion(ends, self.history(traj[:, 0])), scores


class Home(RasterReferenceModel):
    """HOME: raster CNN, agent attention, heatmap decoder, MR sampling, completion."""

    name = "home"
    modes = 6
    paper: ClassVar[str] = "Gilles et al. 2021, HOME"
    map_layers = len(MAP_LAYERS)

    def __init__(
        self,
        task: Task = DEFAULT_TASK,
        dim: int = 64,
        raster_px: int = RASTER_PX,
        extent_m: float = EXTENT_M,
        seed: int = 0,
    ):
        super().__init__(task, dim=dim, raster_px=raster_px, extent_m=extent_m, seed=seed)

    def build(self) -> nn.Module:
        c = self.config
        t = self.task
        return HomeNet(t.t_obs, t.horizon, c["raster_px"], c["extent_m"], c["dim"], self.modes)


@register_model(family="reference", input_kind="Map + Traj.", modes=6, needs_map=True)
def home(task: Task = DEFAULT_TASK, **kw) -> Home:
    """HOME (random weights, for cost only): raster CNN, agent attention, heatmap, 6 samples."""
    return Home.build_random(task, **kw)
