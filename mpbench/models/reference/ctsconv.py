"""CtsConv, the continuous-convolution baseline of ECCO (Walters, Li and Yu 2021, "Trajectory
Prediction using Equivariant Continuous Convolution"; the convolution of Ummenhofer et al.
2020, "Lagrangian Fluid Simulation with Continuous Convolutions"), `ctsconv`: K = 1, input
"Map + Traj.", random (untrained) weights, for cost only.

What the papers and ECCO's public code describe, and what is built:
- cars and lane points are particles; the model steps the scene forward 0.1 s at a time and is
  rolled out over the horizon (30 steps at Argoverse 1's task), every car moving at once;
- a continuous convolution (`ContinuousConv`) gives each car the sum over the particles within
  the radius (40 m, ECCO's `radius_scale`) of a kernel of their relative position times their
  features: the kernel lives on a grid over the radius' square, bilinearly interpolated (8 x 8
  cells, the cell count of Ummenhofer's 4 x 4 x 4), weighted by the window (1 - r^2)^3;
- Ummenhofer's layers: a first layer of three branches (cars -> cars, lane points -> cars, a
  dense layer; 32 channels each), two more of 64 (continuous convolution plus a dense layer,
  ReLU), a last one to 2: the car's next velocity change (scaled by 1 / 128, as Ummenhofer's
  position correction); a car's features are its velocity
  and validity over the last t_obs steps (3 t_obs values), updated as it moves;
- lanes: `lanes` lanelets' points with their direction (ECCO's `lane` and `lane_norm`).

Deviations: each car convolves over its 32 nearest cars and 128 nearest lane points within the
radius (a capped radius search, where Ummenhofer's has no cap: cost linear in the agents, and
the module exports to ONNX), computed densely over those neighbours; the kernel grid is square,
not Ummenhofer's ball-to-cube mapping nor ECCO's polar one; no neighbour-count normalisation,
no ECCO encoder. The focal agent's positions over the rollout are the one trajectory.

`ctsconv`: 805,220 parameters at Argoverse 1's task. ONNX Runtime differs from torch by up to
3e-4 m over the 30-step rollout (the runtimes' rounding accumulates), above the 1e-4 m the
runtime registry accepts as exact; the export of 30 unrolled steps takes minutes.

Published (ECCO paper, quoted by the paper's Table 2; *reported*): 1.08 M parameters, 4.32
GFLOPs, at a scene size not stated.
"""

from __future__ import annotations

import itertools
from typing import ClassVar

import torch
from torch import Tensor, nn

from mpbench.core.task import DEFAULT_TASK, Task
from mpbench.models.reference.base import LaneReferenceModel
from mpbench.models.registry import register_model

RADIUS_M = 40.0
GRID = 8  #: kernel cells per axis
CAR_NEIGHBOURS, LANE_NEIGHBOURS = 32, 128
FIRST_WIDTH, WIDTHS = 32, (64, 64)
LANE_VALUES = 3  #: a lane point's features: its direction (2) and 1
FAR_M = 1e4  #: where the padding particles sit (outside every radius)
#: The last layer's output is scaled by this (Ummenhofer et al.'s 1 / 128), metres per step.
OUTPUT_SCALE = 1.0 / 128
EXAMPLE_LANES = 32


def neighbourhood(
    queries: Tensor, sources: Tensor, mask: Tensor, k: int, cells: Tensor
) -> tuple[Tensor, Tensor]:
    """The k nearest real sources (B, M, 2) of each query (B, N, 2) within RADIUS_M, as flat
    indices (B N k,) into the sources padded with k far ones, and their kernel weights
    (B, N, k, GRID^2): the window (1 - r^2)^3 times the bilinear weights of the relative
    position on the grid. Computed once per step, shared by every layer (the search is the
    same)."""
    b, n, _ = queries.shape
    sources = torch.cat([sources, sources.new_full((b, k, 2), FAR_M)], dim=1)
    mask = torch.cat([mask, mask.new_ones(b, k)], dim=1)  # the far ones beat masked sources
    m = sources.shape[1]
    d2 = ((queries[:, :, None] - sources[:, None]) ** 2).sum(-1)
    d2 = d2.masked_fill(~mask[:, None], 4 * FAR_M**2)
    index = d2.topk(k, dim=-1, largest=False).indices  # (B, N, k)
    flat = (index + torch.arange(b, device=index.device).view(b, 1, 1) * m).reshape(-1)
    near = sources.reshape(b * m, 2).index_select(0, flat).view(b, n, k, 2)
    rel = (near - queries[:, :, None]) / RADIUS_M
    window = (1.0 - (rel**2).sum(-1)).clamp(min=0.0) ** 3  # 0 beyond the radius and padding
    u = (rel.clamp(-1.0, 1.0) + 1.0) * (0.5 * (GRID - 1))  # grid coordinates
    w = (1.0 - (u[..., None] - cells).abs()).clamp(min=0.0)  # (B, N, k, 2, GRID)
    weights = (w[..., 0, :, None] * w[..., 1, None, :]).flatten(-2) * window[..., None]
    return flat, weights


class ContinuousConv(nn.Module):
    """forward(features (B, M, c_in) of the sources, a `neighbourhood` of N queries) ->
    (B, N, c_out): each query's kernel-weighted sum over its neighbours, through the kernel's
    weights (GRID^2 c_in -> c_out)."""

    def __init__(self, c_in: int, c_out: int):
        super().__init__()
        self.kernel = nn.Linear(GRID * GRID * c_in, c_out)

    def forward(self, features: Tensor, index: Tensor, weights: Tensor) -> Tensor:
        b, n, k, _ = weights.shape
        padded = torch.cat([features, features.new_zeros(b, k, features.shape[-1])], dim=1)
        f = padded.reshape(-1, features.shape[-1]).index_select(0, index).view(b, n, k, -1)
        return self.kernel(torch.einsum("bnkg,bnkc->bngc", weights, f).flatten(2))


class CtsConvNet(nn.Module):
    """forward(traj (B, A, T, 6), agent_mask (B, A), lanes (B, L, P, 4), lane_mask (B, L, P))
    -> (trajectories (B, 1, H, 2), logits (B, 1))."""

    def __init__(self, t_obs: int, horizon: int):
        super().__init__()
        self.horizon = horizon
        c = 3 * t_obs
        self.register_buffer("cells", torch.arange(GRID, dtype=torch.float32), persistent=False)
        self.cars0 = ContinuousConv(c, FIRST_WIDTH)
        self.lanes0 = ContinuousConv(LANE_VALUES, FIRST_WIDTH)
        self.dense0 = nn.Linear(c, FIRST_WIDTH)
        widths = (3 * FIRST_WIDTH, *WIDTHS)
        self.convs = nn.ModuleList(ContinuousConv(a, b) for a, b in itertools.pairwise(widths))
        self.denses = nn.ModuleList(nn.Linear(a, b) for a, b in itertools.pairwise(widths))
        self.out_conv = ContinuousConv(widths[-1], 2)
        self.out_dense = nn.Linear(widths[-1], 2)

    def step(self, pos: Tensor, feats: Tensor, cars: Tensor, lane_pos, lane_feats, lane_mask):
        """One 0.1 s step: every car's velocity change (B, A, 2), metres per step."""
        near = neighbourhood(pos, pos, cars, CAR_NEIGHBOURS, self.cells)
        lanes = neighbourhood(pos, lane_pos, lane_mask, LANE_NEIGHBOURS, self.cells)
        x = torch.cat(
            [self.cars0(feats, *near), self.lanes0(lane_feats, *lanes), self.dense0(feats)],
            dim=-1,
        ).relu()
        for conv, dense in zip(self.convs, self.denses, strict=True):
            x = (conv(x, *near) + dense(x)).relu()
        return OUTPUT_SCALE * (self.out_conv(x, *near) + self.out_dense(x))

    def forward(self, traj: Tensor, agent_mask: Tensor, lanes: Tensor, lane_mask: Tensor):
        vel, valid = traj[..., 2:4], traj[..., 4]
        cars = agent_mask & (valid[:, :, -1] > 0.5)
        pos = traj[:, :, -1, 0:2]
        lane_pos = lanes[..., :2].flatten(1, 2)
        direction = lanes[..., 2:4].flatten(1, 2)
        lane_feats = torch.cat([direction, torch.ones_like(direction[..., :1])], dim=-1)
        lane_mask = lane_mask.flatten(1)
        out = []
        for _ in range(self.horizon):
            feats = torch.cat([vel, valid[..., None]], dim=-1).flatten(2)
            v = vel[:, :, -1] + self.step(pos, feats, cars, lane_pos, lane_feats, lane_mask)
            pos = pos + v
            vel = torch.cat([vel[:, :, 1:], v[:, :, None]], dim=2)
            valid = torch.cat([valid[:, :, 1:], cars[..., None].to(valid.dtype)], dim=2)
            out.append(pos[:, 0])
        trajectory = torch.stack(out, dim=1)[:, None]  # (B, 1, H, 2)
        return trajectory, trajectory.new_zeros(trajectory.shape[0], 1)


class CtsConv(LaneReferenceModel):
    """Continuous convolutions over cars and lane points, rolled out step by step."""

    name = "ctsconv"
    modes = 1
    paper: ClassVar[str] = "Walters et al. 2021, ECCO (its CtsConv baseline)"

    def __init__(
        self, task: Task = DEFAULT_TASK, example_lanes: int = EXAMPLE_LANES, seed: int = 0, **lanes
    ):
        super().__init__(task, example_lanes, seed, lanes)

    def build(self) -> nn.Module:
        return CtsConvNet(self.task.t_obs, self.task.horizon)


@register_model(family="reference", input_kind="Map + Traj.", modes=1, needs_map=True)
def ctsconv(task: Task = DEFAULT_TASK, **kw) -> CtsConv:
    """CtsConv (random weights, for cost only): continuous convolutions, rolled out."""
    return CtsConv.build_random(task, **kw)
