"""GOHOME (Gilles et al. 2022, "GOHOME: Graph-Oriented Heatmap Output for future Motion
Estimation"), `gohome`: K = 6, input "Map + Traj.", random (untrained) weights, for cost only.

What the paper describes, and what is built:
- the HD map as a graph of lanelets (`lanes`: pieces of centre lines of 10 points 2 m apart
  within 50 m, the 128 nearest), each encoded by a 1D convolution and a UGRU over its points
  (x, y, direction), width 64; the agents' histories likewise (`heatmap.HistoryEncoder`);
- graph convolutions over the lanelet graph with its four relations, predecessor, successor,
  left and right neighbour (four layers: h <- relu(W h + sum_r A_r W_r h), A_r row-normalised);
  the relations are found in the module from the geometry (a successor starts within 1 m of a
  lanelet's end; a neighbour is parallel, within 5 m to its side): the maps here carry no
  lane topology;
- lanes attend to the agents (4 heads), then each lanelet is fused with the target's encoding;
- the lanelet-wise heatmap: every lanelet predicts the logits of its own curvilinear raster,
  its 10 points x 5 lateral offsets (-2 to 2 m), by an MLP;
- MR-optimised sampling of 6 endpoints over those cells and trajectory completion from each
  endpoint (`heatmap`), as HOME's.

Deviations: widths and layer counts are mpbench's choices (the text this was built from gives
the structure, not all sizes); endpoints are sampled on the lanelets' cells directly, where the
paper projects them onto an image grid first (the same points, without the grid's cost); one
more lanelet, along the focal agent's heading from its position, is added in the module, so a
scene without map lanes still has somewhere to put a heatmap; no lane-scoring step selecting
the lanes to decode (every lanelet is decoded).

`gohome`: 200,430 parameters at Argoverse 1's task.

Published (GOHOME paper, quoted by the paper's Table 2; *reported*): 0.40 M parameters, 0.09
GFLOPs, at a scene size not stated.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import ClassVar

import torch
from torch import Tensor, nn

from mpbench.core.task import DEFAULT_TASK, Task
from mpbench.models.blocks import NEG, MultiHeadAttention
from mpbench.models.features import POS_SCALE
from mpbench.models.reference.base import LaneReferenceModel
from mpbench.models.reference.heatmap import Completion, HistoryEncoder, greedy_endpoints
from mpbench.models.reference.lanes import LANE_FEATURES, LaneSettings
from mpbench.models.registry import register_model

RELATIONS = 4  #: predecessor, successor, left, right
GCN_LAYERS = 4
HEADS = 4
LATERAL_OFFSETS_M = (-2.0, -1.0, 0.0, 1.0, 2.0)
NEIGHBOUR_GAP_M = 5.0  #: a left / right neighbour's centre is at most this far
PARALLEL = 0.5  #: cosine between the directions of neighbours, at least
EXAMPLE_LANES = 32  #: lanelets of the example scene by default


class LaneEncoder(nn.Module):
    """forward(lanes (B, L, P, 4), mask (B, L, P)) -> (B, L, dim): Conv1d(4, dim, 3) + ReLU
    over the points (padding zeroed), then a GRU."""

    def __init__(self, dim: int):
        super().__init__()
        self.register_buffer("scale", torch.tensor([POS_SCALE, POS_SCALE, 1.0, 1.0]), False)
        self.conv = nn.Conv1d(len(LANE_FEATURES), dim, 3, padding=1)
        self.gru = nn.GRU(dim, dim, batch_first=True)

    def forward(self, lanes: Tensor, mask: Tensor) -> Tensor:
        b, n, p, f = lanes.shape
        x = (lanes * self.scale).reshape(b * n, p, f).transpose(1, 2)
        h = self.conv(x).relu() * mask.reshape(b * n, 1, p)
        _, last = self.gru(h.transpose(1, 2))
        return last[0].reshape(b, n, -1)


def relations(lanes: Tensor, mask: Tensor, spacing_m: float) -> Tensor:
    """(B, 4, L, L) row-normalised adjacency: predecessor, successor, left, right."""
    real = mask.any(dim=-1)
    count = mask.sum(dim=-1, keepdim=True).clamp(min=1)
    last = (count - 1)[..., None].expand(-1, -1, 1, lanes.shape[-1])
    end = torch.gather(lanes, 2, last)[:, :, 0, :2]
    start = lanes[:, :, 0, :2]
    centre = (lanes[..., :2] * mask[..., None]).sum(dim=2) / count
    heading = lanes[:, :, 0, 2:4]
    pair = real[:, :, None] & real[:, None, :]
    pair = pair & ~torch.eye(lanes.shape[1], dtype=torch.bool, device=lanes.device)
    succ = ((end[:, :, None] - start[:, None]) ** 2).sum(-1) < (0.5 * spacing_m) ** 2
    rel = centre[:, None] - centre[:, :, None]  # (B, L, L, 2): j's centre from i's
    side = heading[:, :, None, 0] * rel[..., 1] - heading[:, :, None, 1] * rel[..., 0]
    near = ((rel**2).sum(-1) < NEIGHBOUR_GAP_M**2) & (
        (heading[:, :, None] * heading[:, None]).sum(-1) > PARALLEL
    )
    adj = (
        torch.stack([succ.transpose(1, 2), succ, near & (side > 0), near & (side < 0)], dim=1)
        & pair[:, None]
    )
    adj = adj.to(lanes.dtype)
    return adj / adj.sum(dim=-1, keepdim=True).clamp(min=1.0)


class GraphLayer(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.own = nn.Linear(dim, dim)
        self.rel = nn.ModuleList(nn.Linear(dim, dim, bias=False) for _ in range(RELATIONS))

    def forward(self, h: Tensor, adj: Tensor) -> Tensor:
        out = self.own(h)
        for r, lin in enumerate(self.rel):
            out = out + torch.matmul(adj[:, r], lin(h))
        return out.relu()


class GohomeNet(nn.Module):
    """forward(traj (B, A, T, 6), agent_mask (B, A), lanes (B, L, P, 4), lane_mask (B, L, P))
    -> (trajectories (B, 6, H, 2), logits (B, 6))."""

    def __init__(self, horizon: int, dim: int, modes: int, lanes: LaneSettings):
        super().__init__()
        self.modes, self.spacing = modes, lanes.spacing_m
        ego = torch.zeros(1, 1, lanes.points, len(LANE_FEATURES))
        ego[..., 0] = lanes.spacing_m * torch.arange(lanes.points)
        ego[..., 2] = 1.0
        self.register_buffer("ego", ego, persistent=False)
        self.register_buffer("offsets", torch.tensor(LATERAL_OFFSETS_M), persistent=False)
        self.lanes = LaneEncoder(dim)
        self.agents = HistoryEncoder(dim)
        self.gcn = nn.ModuleList(GraphLayer(dim) for _ in range(GCN_LAYERS))
        self.attention = MultiHeadAttention(dim, dim, dim, HEADS)
        self.fuse = nn.Sequential(nn.Linear(2 * dim, dim), nn.ReLU())
        cells = lanes.points * len(LATERAL_OFFSETS_M)
        self.heatmap = nn.Sequential(nn.Linear(dim, dim), nn.ReLU(), nn.Linear(dim, cells))
        self.history = HistoryEncoder(dim)
        self.completion = Completion(dim, horizon)

    def forward(self, traj: Tensor, agent_mask: Tensor, lanes: Tensor, lane_mask: Tensor):
        b = traj.shape[0]
        lanes = torch.cat([self.ego.expand(b, -1, -1, -1), lanes], dim=1)
        mask = torch.cat([lane_mask.new_ones(b, 1, lanes.shape[2]), lane_mask], dim=1)
        h = self.lanes(lanes, mask)
        adj = relations(lanes, mask, self.spacing)
        for layer in self.gcn:
            h = layer(h, adj)
        agents = self.agents(traj)  # (B, A, dim)
        h = h + self.attention(h, agents, agent_mask)
        h = self.fuse(torch.cat([h, agents[:, :1].expand_as(h)], dim=-1))
        p, w = lanes.shape[2], self.offsets.shape[0]
        logits = self.heatmap(h).unflatten(-1, (p, w))  # (B, L, P, W)
        logits = logits.masked_fill(~mask[..., None], NEG).flatten(1)
        normal = torch.stack([-lanes[..., 3], lanes[..., 2]], dim=-1)
        cells = lanes[..., None, :2] + self.offsets[:, None] * normal[..., None, :]
        ends, scores = greedy_endpoints(logits, cells.flatten(1, 3), self.modes)
        return self.completion(ends, self.history(traj[:, 0])), scores


class Gohome(LaneReferenceModel):
    """GOHOME: lanelet graph encoder, lane-agent attention, lanelet-wise heatmap."""

    name = "gohome"
    modes = 6
    paper: ClassVar[str] = "Gilles et al. 2022, GOHOME"

    def __init__(
        self,
        task: Task = DEFAULT_TASK,
        dim: int = 64,
        example_lanes: int = EXAMPLE_LANES,
        seed: int = 0,
        **lanes,
    ):
        super().__init__(task, example_lanes, seed, lanes, dim=dim)

    def build(self) -> nn.Module:
        c = self.config
        cfg = LaneSettings(**{k: c[k] for k in asdict(LaneSettings())})
        return GohomeNet(self.task.horizon, c["dim"], self.modes, cfg)


@register_model(family="reference", input_kind="Map + Traj.", modes=6, needs_map=True)
def gohome(task: Task = DEFAULT_TASK, **kw) -> Gohome:
    """GOHOME (random weights, for cost only): lanelet graph, lane-agent attention, heatmap."""
    return Gohome.build_random(task, **kw)
