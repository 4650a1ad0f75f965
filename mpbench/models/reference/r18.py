"""The rasterised ResNet-18 baselines of VectorNet (Gao et al. 2020, Sec. 4.1.3 and Table 4),
`r18_k3_c1_r100` and `r18_k3_c1_r400`: K = 1, input "Map + Traj.", random (untrained) weights,
for cost only. "R18-kM-cN-rS" is "the ResNet-18 model with kernel size M x M, crop patch size
N x N and input resolution S x S" (VectorNet, Table 4).

What the paper says, and what is built:
- the scene is rendered as N = t_obs past frames (20 for Argoverse 1) of 3 channels, "road map
  information and the detected object bounding boxes", stacked into a 3N-channel image (60 at
  Argoverse 1's task, 150 at Argoverse 2's); 400 pixels span 130 m on Argoverse, so r400 is
  0.325 m and r100 1.3 m a pixel (`extent_m`). Here a frame's channels are the drivable area
  (`raster.map_raster`, numpy preprocessing in `encode`, the same in every frame), the focal
  agent and the other agents at that step, each drawn as a car-sized square (`AgentRaster`,
  in the module: its count of multiply-adds is zero);
- "a ResNet-18 as the ConvNet backbone" (`resnet.ResNet18`, with 3N input channels and the
  blocks' convolutions M x M: k3 is the standard 3 x 3);
- "we crop the feature patch around the target vehicle from the convolutional feature map, and
  average pool over all the spatial locations of the cropped feature map": the N x N cells (c1:
  one) of the stride-32 feature map around the focal agent's cell, averaged;
- "fed into a fully connected layer to predict the future coordinates in parallel":
  Linear(512, 2 H), one trajectory, logit 0.

Deviations: rendered around the focal agent (the paper renders around the self-driving car
and crops at the target; centring on the target is the same crop without the car's offset), in
its heading frame; agents as squares (the data has no boxes); the map as one drivable-area
channel per frame, not the paper's three colour channels of lanes and boxes.

`r18_k3_c1_r100`: 11,386,044 parameters at Argoverse 1's task (the trunk 11,355,264 with its
60-channel stem, the head 30,780); `r18_k3_c1_r400` the same 11,386,044 parameters.

Published (VectorNet Table 4, quoted by the paper's Table 2; *reported*): 0.66 GFLOPs (r100) and
10.56 GFLOPs (r400), 246 K parameters each, "prediction decoder not counted". The ResNet-18 of
torchvision, or of He et al., has 11.2 M parameters without its classifier, 45 times that; the
published 246 K fits instead a ResNet of 32 channels throughout without the stages' stride:
a 7 x 7 stem 60 -> 32 (94,080 weights) and 16 3 x 3 convolutions 32 -> 32 (147,456) give
241,536 (+ batch norms), and its k5 and k7 rows (509 K, 902 K) follow the same arithmetic
(16 x 1,024 x 25 and x 49, + 94,080); at 100 x 100 such a net costs 0.33 GMACs = 0.66 GFLOPs
and at 400 x 400 10.5 GFLOPs, the published figures. The paper calls that network ResNet-18;
mpbench builds the ResNet-18 the name says and reports the gap.
"""

from __future__ import annotations

from typing import ClassVar

import torch
from torch import Tensor, nn

from mpbench.core.task import DEFAULT_TASK, Task
from mpbench.models.reference.base import RasterReferenceModel
from mpbench.models.reference.raster import AgentRaster
from mpbench.models.reference.resnet import FEATURE_STRIDE, STAGE_WIDTHS, ResNet18
from mpbench.models.registry import register_model

#: Metres the raster spans on Argoverse (VectorNet 4.1.3: "400 pixels correspond to ... 130
#: meters in the Argoverse dataset").
ARGOVERSE_EXTENT_M = 130.0
CHANNELS_PER_FRAME = 3  #: drivable area, the focal agent, the other agents


def feature_cell(px: int) -> int:
    """The row (= column) of the stride-32 feature map holding the raster's centre pixel."""
    return (px // 2) // FEATURE_STRIDE


class RasterResNetNet(nn.Module):
    """forward(traj (B, A, T, 6), agent_mask (B, A), map_raster (B, 1, px, px)) ->
    (trajectories (B, 1, H, 2), logits (B, 1))."""

    def __init__(self, t_obs: int, horizon: int, px: int, extent_m: float, kernel: int, crop: int):
        super().__init__()
        self.horizon, self.crop, self.cell = horizon, crop, feature_cell(px)
        self.agents = AgentRaster(px, extent_m)
        self.trunk = ResNet18(CHANNELS_PER_FRAME * t_obs, kernel)
        self.head = nn.Linear(STAGE_WIDTHS[-1], 2 * horizon)

    def forward(self, traj: Tensor, agent_mask: Tensor, map_raster: Tensor):
        agents = self.agents(traj, agent_mask)  # (B, 2, T, px, px)
        frames = map_raster[:, :, None].expand(-1, -1, agents.shape[2], -1, -1)
        image = torch.cat([frames, agents], dim=1).flatten(1, 2)  # (B, 3 T, px, px)
        features = self.trunk(image)
        lo = max(self.cell - self.crop // 2, 0)
        patch = features[:, :, lo : lo + self.crop, lo : lo + self.crop]
        out = self.head(patch.mean(dim=(2, 3)))
        return out.unflatten(-1, (1, self.horizon, 2)), out.new_zeros(out.shape[0], 1)


class RasterResNet(RasterReferenceModel):
    """VectorNet's rasterised baseline: a 3 t_obs-channel raster, ResNet-18, a crop, one FC."""

    modes = 1
    paper: ClassVar[str] = "Gao et al. 2020, VectorNet, Table 4"
    default_px: ClassVar[int] = 100
    loose_keys = ("seed", "raster_px")  #: the raster's size does not shape the weights

    def __init__(
        self,
        task: Task = DEFAULT_TASK,
        raster_px: int | None = None,
        extent_m: float = ARGOVERSE_EXTENT_M,
        kernel: int = 3,
        crop: int = 1,
        seed: int = 0,
    ):
        px = self.default_px if raster_px is None else raster_px
        super().__init__(task, raster_px=px, extent_m=extent_m, kernel=kernel, crop=crop, seed=seed)

    def build(self) -> nn.Module:
        c = self.config
        return RasterResNetNet(
            self.task.t_obs,
            self.task.horizon,
            c["raster_px"],
            c["extent_m"],
            c["kernel"],
            c["crop"],
        )


class R18K3C1R100(RasterResNet):
    name = "r18_k3_c1_r100"
    default_px = 100


class R18K3C1R400(RasterResNet):
    name = "r18_k3_c1_r400"
    default_px = 400


@register_model(family="reference", input_kind="Map + Traj.", modes=1, needs_map=True)
def r18_k3_c1_r100(task: Task = DEFAULT_TASK, **kw) -> RasterResNet:
    """VectorNet's R18-k3-c1-r100 (random weights, for cost only): ResNet-18, 100 px raster."""
    return R18K3C1R100.build_random(task, **kw)


@register_model(family="reference", input_kind="Map + Traj.", modes=1, needs_map=True)
def r18_k3_c1_r400(task: Task = DEFAULT_TASK, **kw) -> RasterResNet:
    """VectorNet's R18-k3-c1-r400 (random weights, for cost only): ResNet-18, 400 px raster."""
    return R18K3C1R400.build_random(task, **kw)
