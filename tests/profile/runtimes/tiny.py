"""Tiny torch models for the runtime tests: `TinyModel` (two Linear layers over the focal agent
and a masked mean of all agents; the trajectory models' inputs, so `predict` works on scenes),
`NoLinear` (one scale parameter: nothing for int8 to quantise), `TinyLstm` (an LSTM dynamo
cannot trace), `IgnoresModule` (a `predict` that never calls `self.module`) and `UnusedLinear`
(a Linear layer for int8 to quantise that the forward never uses)."""

from __future__ import annotations

import torch
from torch import nn

from mpbench.models.base import TorchModel
from mpbench.models.lstm_mhsa import encode_batch, example_batch

HIDDEN = 16


class TinyNet(nn.Module):
    """(traj (B, A, T, 6), agent_mask (B, A)) -> (trajectories (B, K, H, 2), logits (B, K))."""

    def __init__(self, modes: int, horizon: int):
        super().__init__()
        self.modes, self.horizon = modes, horizon
        self.hidden = nn.Linear(12, HIDDEN)
        self.traj = nn.Linear(HIDDEN, modes * horizon * 2)
        self.logits = nn.Linear(HIDDEN, modes)

    def forward(self, traj, agent_mask):
        last = traj[:, :, -1]  # (B, A, 6)
        w = agent_mask.to(last.dtype)[..., None]
        pooled = (last * w).sum(1) / w.sum(1).clamp(min=1.0)
        h = torch.relu(self.hidden(torch.cat([last[:, 0], pooled], dim=-1)))
        out = self.traj(h).reshape(-1, self.modes, self.horizon, 2)
        return out.cumsum(dim=2), self.logits(h)


class TinyModel(TorchModel):
    """A contract torch model around TinyNet, with the LSTM models' encoding."""

    name = "tiny"
    modes = 2

    def build(self) -> nn.Module:
        return TinyNet(self.modes, self.task.horizon)

    def encode(self, scenes, maps=None):
        return encode_batch(scenes, maps, None, self.task)

    def example_inputs(self, n_agents: int):
        return example_batch(n_agents, None, self.task)


class ScaleNet(nn.Module):
    """The focal agent's last position, scaled: no Linear, no LSTM."""

    def __init__(self, horizon: int):
        super().__init__()
        self.horizon = horizon
        self.scale = nn.Parameter(torch.ones(()))

    def forward(self, traj, agent_mask):
        last = traj[:, :1, -1:, :2] * self.scale  # (B, 1, 1, 2)
        out = last.expand(-1, 1, self.horizon, 2)
        return out, out.new_zeros(out.shape[:2])


class NoLinear(TinyModel):
    name = "no_linear"
    modes = 1

    def build(self) -> nn.Module:
        return ScaleNet(self.task.horizon)


class LstmNet(nn.Module):
    """An LSTM over the focal agent's history, then TinyNet's heads: dynamo cannot trace the
    LSTM, so torch.compile runs that frame in eager."""

    def __init__(self, modes: int, horizon: int):
        super().__init__()
        self.modes, self.horizon = modes, horizon
        self.lstm = nn.LSTM(6, HIDDEN, batch_first=True)
        self.traj = nn.Linear(HIDDEN, modes * horizon * 2)
        self.logits = nn.Linear(HIDDEN, modes)

    def forward(self, traj, agent_mask):
        _, (h, _) = self.lstm(traj[:, 0])
        out = self.traj(h[-1]).reshape(-1, self.modes, self.horizon, 2)
        return out.cumsum(dim=2), self.logits(h[-1])


class TinyLstm(TinyModel):
    name = "tiny_lstm"

    def build(self) -> nn.Module:
        return LstmNet(self.modes, self.task.horizon)


class IgnoresModule(TinyModel):
    """A `predict` that runs a module of its own, never `self.module`: a runtime swapped into
    `module` changes nothing."""

    name = "ignores_module"

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.own = self.module

    def predict(self, scenes, maps=None):
        swapped, self.module = self.module, self.own
        try:
            return super().predict(scenes, maps)
        finally:
            self.module = swapped


class UnusedNet(ScaleNet):
    """ScaleNet with a Linear layer its forward never uses: int8 quantises it, to no effect."""

    def __init__(self, horizon: int):
        super().__init__(horizon)
        self.unused = nn.Linear(4, 4)


class UnusedLinear(NoLinear):
    name = "unused_linear"

    def build(self) -> nn.Module:
        return UnusedNet(self.task.horizon)
