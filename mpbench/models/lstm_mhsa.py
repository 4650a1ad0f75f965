"""The paper's LSTM with multi-head self-attention (Sec. 3.2.1), without and with goal points.

Both are made for a task (`mpbench.core.task.Task`): T = `task.t_obs` observed steps in, H =
`task.horizon` steps out (20 and 30 for Argoverse 1's task, 50 and 60 for Argoverse 2's); the
weights do not depend on T or H (the LSTMs run over time), but a checkpoint records its task.

`lstm_mhsa` (K = 1, input "Traj."), 19,410 parameters with the defaults:
  1. every agent's observed window (`mpbench.models.features`: x, y, dx, dy, valid, scaled by
     `INPUT_SCALE`) -> Linear(5, 16) + ReLU per step -> LSTM(16, 32) -> the last hidden state;
     a learned 32-d focal vector is added to the agent flagged focal, then LayerNorm;
  2. 4-head self-attention across all agents (width 32, key padding mask): invariant to the
     number and order of the agents;
  3. context = Linear(64, 32) + tanh of [focal encoding, focal row of the attention];
  4. LSTM decoder: an LSTMCell(16, 32) whose hidden state starts at the context, run H steps
     autoregressively: input Linear(2, 16) + ReLU of the previous step's displacement (the focal
     agent's last observed velocity first), output Linear(32, 2) the next displacement; the
     trajectory is their running sum (the focal frame's origin is the last observed position).
     The single mode's logit is a constant 0 (probability 1).
`lstm_mhsa_goals` (K = 1, input "Map* + Traj."), 25,810 parameters: goal points (B, G, 2)
(`mpbench.models.goals.goal_points_batch`, G = 32 by default) -> Linear(2, 32) + ReLU + Linear(32,
32)
-> 4-head attention from the focal encoding (query) to the goal embeddings (keys, values); its
output joins the context: Linear(96, 32) + tanh of [focal, social, goal context].

Deviations from the paper and its public code (mapfe4mp `social_lstm_mhsa.py`, ~23.7 k parameters,
hidden 32, 30 autoregressive steps):
- The focal agent is identifiable: its own frame, index 0 and a focal flag, seen by the encoder
  (the public model picked the agent to predict by an index, `agent_idx`, after the attention).
- Inputs are positions and velocities in the focal frame with a validity channel (the public
  encoder read either positions or displacements, `use_rel_disp`, with gaps not marked).
- One self-attention block (b = 1, as in the public code). Attention is computed for every
  agent, as the paper's quadratic-cost discussion assumes, though with one block only the focal
  row reaches the decoder: an optimised version could compute that row alone.
- Plain-matmul attention with a key padding mask, scaled by 1/sqrt(d_head); a scene batch is
  padded instead of looping over scenes one by one.
- The goal fusion (focal -> goals attention, its output concatenated into the decoder's
  context) is our reading of the paper's "concatenate this information ... together with the
  model's social context features"; we found no public version of this variant in that form
  (the repository's later `mapfe4mp.py` is a different, larger GNN and centre-line model).
- No adversarial (GAN) branch and no noise input; the decoder context is Linear + tanh (public:
  LayerNorm, then an MLP with LeakyReLU); the step embedding of the decoder is 16-d.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from mpbench.core.contract import MapLookup
from mpbench.core.scene import Scene
from mpbench.core.task import DEFAULT_TASK, Task
from mpbench.models.base import Batch, TorchModel, as_tensors
from mpbench.models.blocks import MultiHeadAttention, per_real_row, skips_padding
from mpbench.models.features import (
    INPUT_SCALE,
    POS_SCALE,
    encode_tracks,
    example_tracks,
    track_channels,
)
from mpbench.models.registry import register_model

#: Speed (m/s) at which the example scene's goal points reach ahead over the horizon.
EXAMPLE_GOAL_SPEED_MPS = 10.0


class LstmMhsaNet(nn.Module):
    """forward(traj (B, A, T, 6), agent_mask (B, A) bool[, goals (B, G, 2)]) ->
    (trajectories (B, 1, horizon, 2), logits (B, 1))."""

    def __init__(self, hidden: int, embed: int, heads: int, goals: bool, horizon: int):
        super().__init__()
        self.horizon, self.use_goals = horizon, goals
        self.register_buffer("scale", torch.tensor(INPUT_SCALE), persistent=False)
        self.embed = nn.Linear(5, embed)
        self.encoder = nn.LSTM(embed, hidden, batch_first=True)
        self.focal = nn.Parameter(torch.zeros(hidden))
        self.norm = nn.LayerNorm(hidden)
        self.social = MultiHeadAttention(hidden, hidden, hidden, heads)
        parts = 2
        if goals:
            self.goal_embed = nn.Sequential(
                nn.Linear(2, hidden), nn.ReLU(), nn.Linear(hidden, hidden)
            )
            self.goal_attn = MultiHeadAttention(hidden, hidden, hidden, heads)
            parts = 3
        self.context = nn.Sequential(nn.Linear(parts * hidden, hidden), nn.Tanh())
        self.step_embed = nn.Linear(2, embed)
        self.decoder = nn.LSTMCell(embed, hidden)
        self.out = nn.Linear(hidden, 2)

    def encode_agents(self, traj: Tensor, agent_mask: Tensor) -> Tensor:
        """(B, A, T, 6), (B, A) -> (B, A, hidden); in training, the LSTM runs on the real
        agents only (`per_real_row`)."""
        b, a, t, c = traj.shape
        rows = (traj.reshape(b * a, t, c),)
        h = per_real_row(self._encode_one, rows, agent_mask.reshape(b * a), skips_padding(self))
        return h.reshape(b, a, -1)

    def _encode_one(self, traj: Tensor) -> Tensor:
        """Agents' windows (N, T, 6) -> (N, hidden)."""
        x = traj * self.scale
        _, (h, _) = self.encoder(torch.relu(self.embed(x[..., :5])))
        return self.norm(h[-1] + x[:, 0, 5:6] * self.focal)

    def forward(self, traj: Tensor, agent_mask: Tensor, goals: Tensor | None = None):
        h = self.encode_agents(traj, agent_mask)
        focal = h[:, :1]  # (B, 1, hidden)
        social = self.social(h, h, agent_mask)[:, 0]
        parts = [focal[:, 0], social]
        if self.use_goals:
            g = self.goal_embed(goals * POS_SCALE)
            parts.append(self.goal_attn(focal, g)[:, 0])
        hd = self.context(torch.cat(parts, dim=-1))
        cd = torch.zeros_like(hd)
        step = traj[:, 0, -1, 2:4]  # the focal agent's last observed velocity, m/step
        steps = []
        for _ in range(self.horizon):
            hd, cd = self.decoder(torch.relu(self.step_embed(step)), (hd, cd))
            step = self.out(hd)
            steps.append(step)
        trajectory = torch.stack(steps, dim=1).cumsum(dim=1)[:, None]  # (B, 1, T, 2)
        return trajectory, trajectory.new_zeros(trajectory.shape[:2])


class LstmMhsa(TorchModel):
    """LSTM encoder, 4-head self-attention across agents, autoregressive LSTM decoder; K = 1."""

    name = "lstm_mhsa"
    modes = 1
    goals = False

    def __init__(
        self,
        task: Task = DEFAULT_TASK,
        hidden: int = 32,
        embed: int = 16,
        heads: int = 4,
        n_goals: int = 32,
        seed: int = 0,
    ):
        kw = dict(hidden=hidden, embed=embed, heads=heads, seed=seed)
        if self.goals:
            kw["n_goals"] = n_goals  # GoalSettings.n_goals; the module takes any G
        super().__init__(task, **kw)

    def build(self) -> nn.Module:
        c = self.config
        return LstmMhsaNet(c["hidden"], c["embed"], c["heads"], self.goals, self.task.horizon)

    def encode(self, scenes: list[Scene], maps: MapLookup | None = None) -> Batch:
        return encode_batch(scenes, maps, self.config.get("n_goals"), self.task)

    def example_inputs(self, n_agents: int) -> tuple[Tensor, ...]:
        return example_batch(n_agents, self.config.get("n_goals"), self.task)


class LstmMhsaGoals(LstmMhsa):
    """LSTM-MHSA with goal points attended to by the focal agent; K = 1."""

    name = "lstm_mhsa_goals"
    goals = True


def encode_batch(
    scenes: list[Scene], maps: MapLookup | None, n_goals: int | None, task: Task
) -> Batch:
    """Inputs (traj, agent_mask[, goals]) of the trajectory models (LSTM and Set Transformer)
    for `task`; with `n_goals`, that many goal points per scene at the task's horizon
    (`mpbench.models.goals`; without a map, its documented constant-velocity line)."""
    tr = encode_tracks(scenes, task)
    arrays = [tr.traj, tr.agent_mask]
    if n_goals is not None:
        from mpbench.models.goals import GoalSettings, goal_points_batch

        settings = GoalSettings(n_goals=n_goals).for_task(task)
        arrays.append(goal_points_batch(scenes, maps, settings))
    target = valid = None
    if tr.target is not None:
        target, valid = as_tensors(tr.target, tr.target_valid)
    return Batch(as_tensors(*arrays), tr.origin, tr.heading, target, tr.scene_ids, valid)


def example_batch(n_agents: int, n_goals: int | None, task: Task) -> tuple[Tensor, ...]:
    """(traj (1, n, t_obs, 6), agent_mask (1, n)[, goals (1, G, 2)]) of a made-up scene of
    `task`; the goals lie ahead of the focal agent, up to `EXAMPLE_GOAL_SPEED_MPS` over the
    horizon (30 m at 3 s), and within 10 m to either side."""
    xy, valid = example_tracks(n_agents, task)
    arrays = [track_channels(xy, valid), valid.any(axis=-1)]
    if n_goals is not None:
        g = torch.Generator().manual_seed(0)
        reach = EXAMPLE_GOAL_SPEED_MPS * task.seconds[1]
        goals = torch.rand(1, n_goals, 2, generator=g) * torch.tensor([reach, 20.0])
        return (*as_tensors(*arrays), goals - torch.tensor([0.0, 10.0]))
    return as_tensors(*arrays)


@register_model(family="ours", input_kind="Traj.", modes=1)
def lstm_mhsa(task: Task = DEFAULT_TASK, **kw) -> LstmMhsa:
    """LSTM-MHSA (the paper's LSTM, K=1): LSTM encoder, 4-head self-attention, LSTM decoder."""
    return LstmMhsa.create(task, **kw)


@register_model(family="ours", input_kind="Map* + Traj.", modes=1, needs_map=True)
def lstm_mhsa_goals(task: Task = DEFAULT_TASK, **kw) -> LstmMhsaGoals:
    """LSTM-MHSA + goals (K=1): goal points attended to by the focal agent, in the context."""
    return LstmMhsaGoals.create(task, **kw)
