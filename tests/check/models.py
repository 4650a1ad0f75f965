"""Tiny torch models for the checker's tests, each broken in the one way a user's model is:
no batch axis, the wrong horizon, probabilities where logits are declared, NaN at one agent, a
per-scene Python loop the exporter cannot make dynamic, an op no MAC counter counts. All build on
the runtime tests' `TinyModel` (two Linear layers; the LSTM models' inputs, so `predict` works on
scenes)."""

from __future__ import annotations

import torch

from tests.profile.runtimes.tiny import TinyModel, TinyNet


class NoBatchAxis(TinyModel):
    """example_inputs(N) as (T, A, 6) and (A,): no leading batch of one scene."""

    name = "no_batch_axis"

    def example_inputs(self, n_agents: int):
        traj, mask = super().example_inputs(n_agents)
        return traj[0].transpose(0, 1).contiguous(), mask[0]


class WrongHorizon(TinyModel):
    """Predicts 10 steps fewer than the task asks."""

    name = "wrong_horizon"

    def build(self):
        return TinyNet(self.modes, self.task.horizon - 10)


class SoftmaxNet(TinyNet):
    def forward(self, traj, agent_mask):
        out, logits = super().forward(traj, agent_mask)
        return out, torch.softmax(logits, dim=-1)


class ProbabilitiesAsLogits(TinyModel):
    """Its module ends in a softmax, but it keeps the default module_outputs = LOGITS."""

    name = "probabilities_as_logits"

    def build(self):
        return SoftmaxNet(self.modes, self.task.horizon)


class OthersMeanNet(TinyNet):
    """The focal agent beside the mean of the *other* agents: 0 / 0 with one agent."""

    def forward(self, traj, agent_mask):
        last = traj[:, :, -1]
        w = agent_mask.to(last.dtype)[..., None]
        others = ((last * w).sum(1) - last[:, 0]) / (w.sum(1) - 1.0)
        h = torch.relu(self.hidden(torch.cat([last[:, 0], others], dim=-1)))
        out = self.traj(h).reshape(-1, self.modes, self.horizon, 2)
        return out.cumsum(dim=2), self.logits(h)


class NanAtOneAgent(TinyModel):
    name = "nan_at_one_agent"

    def build(self):
        return OthersMeanNet(self.modes, self.task.horizon)


class PerSceneLoopNet(TinyNet):
    """Runs each scene of the batch on its own: the exporter fixes the batch axis."""

    def forward(self, traj, agent_mask):
        parts = []
        for b in range(traj.shape[0]):
            parts.append(super().forward(traj[b : b + 1], agent_mask[b : b + 1]))
        return torch.cat([p[0] for p in parts]), torch.cat([p[1] for p in parts])


class PerSceneLoop(TinyModel):
    name = "per_scene_loop"

    def build(self):
        return PerSceneLoopNet(self.modes, self.task.horizon)


class PairwiseNet(TinyNet):
    """Adds the mean pairwise distance of the agents: `torch.cdist`, which no counter counts."""

    def forward(self, traj, agent_mask):
        out, logits = super().forward(traj, agent_mask)
        last = traj[:, :, -1, :2]
        return out, logits + torch.cdist(last, last).mean(dim=(1, 2))[:, None]


class UncountedOp(TinyModel):
    name = "uncounted_op"

    def build(self):
        return PairwiseNet(self.modes, self.task.horizon)
