"""`gru_mlp`: a GRU encoder and an MLP decoder with six modes, as an mpbench plug-in.

A guide to the contract by example (docs/plugins.md spells it out). Three pieces:

1. `GruMlpNet`, a plain `torch.nn.Module`: what mpbench counts, times, exports and trains.
   forward(traj (B, A, T, 6), agent_mask (B, A) bool) -> (trajectories (B, 6, H, 2),
   logits (B, 6)). B is the batch of scenes and comes first in every input and output; A is
   the agents, padded to the batch's largest scene (`agent_mask` False on padding); T the task's
   observed steps, H its predicted steps. Trajectories are metres in the focal agent's frame.
2. `GruMlp`, a `mpbench.models.base.TorchModel`: it builds the module (`build`), turns scenes
   into its inputs (`encode`) and makes inputs for one made-up scene of N agents
   (`example_inputs`). The base class gives `predict` (batches, softmax of the logits, back to
   the city frame), checkpoints and the seeded initialisation.
3. `gru_mlp`, the factory `register_model` registers, and which the entry point in
   `pyproject.toml` makes known to mpbench.

The model:
  every agent's observed window -> GRU(6, hidden) -> its last hidden state;
  context = [the focal agent's state, the mean state of the other real agents];
  MLP(2 * hidden -> width -> 6 x (H x 2 + 1)): per mode, H offsets from the focal agent's
  constant-velocity path (so an untrained model already predicts a plausible line) and a logit.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from mpbench.core.contract import MapLookup
from mpbench.core.scene import Scene
from mpbench.core.task import DEFAULT_TASK, Task
from mpbench.models.base import Batch, TorchModel, as_tensors
from mpbench.models.features import INPUT_SCALE, encode_tracks, example_tracks, track_channels
from mpbench.models.registry import register_model

MODES = 6  #: trajectories per scene (K), as both Argoverse leaderboards score
#: Channel of `traj` where the velocity (dx, dy, metres per step) starts
#: (`mpbench.models.features.CHANNELS`: x, y, dx, dy, valid, focal).
VELOCITY = slice(2, 4)


class GruMlpNet(nn.Module):
    """forward(traj (B, A, T, 6), agent_mask (B, A) bool) -> (trajectories (B, K, H, 2),
    logits (B, K)); the focal agent is agent 0 of every scene."""

    def __init__(self, hidden: int, width: int, modes: int, horizon: int):
        super().__init__()
        self.modes, self.horizon = modes, horizon
        # Positions in tens of metres, the other channels as they are (features.INPUT_SCALE).
        self.register_buffer("scale", torch.tensor(INPUT_SCALE), persistent=False)
        self.encoder = nn.GRU(len(INPUT_SCALE), hidden, batch_first=True)
        self.decoder = nn.Sequential(
            nn.Linear(2 * hidden, width),
            nn.ReLU(),
            nn.Linear(width, modes * (horizon * 2 + 1)),
        )
        # Steps 1..H: the constant-velocity path is velocity x step.
        steps = torch.arange(1, horizon + 1, dtype=torch.float32)
        self.register_buffer("steps", steps[:, None], persistent=False)

    def forward(self, traj: Tensor, agent_mask: Tensor) -> tuple[Tensor, Tensor]:
        b, a, t, c = traj.shape
        # One GRU pass over every agent of every scene: (B * A, T, C) -> (B, A, hidden).
        _, h = self.encoder((traj * self.scale).reshape(b * a, t, c))
        h = h[-1].reshape(b, a, -1)
        # The mean over the other real agents: padding (mask False) weighs nothing, so a scene
        # predicts the same alone or padded in a batch (mpbench checks that `predict` agrees).
        weight = agent_mask[:, 1:, None].to(h.dtype)
        others = (h[:, 1:] * weight).sum(dim=1) / weight.sum(dim=1).clamp(min=1.0)
        out = self.decoder(torch.cat([h[:, 0], others], dim=-1))
        offsets = out[:, : -self.modes].reshape(b, self.modes, self.horizon, 2)
        logits = out[:, -self.modes :]
        # The focal agent's last observed velocity, carried on over the horizon, plus offsets.
        velocity = traj[:, 0, -1, VELOCITY]  # (B, 2), metres per step, focal frame
        base = velocity[:, None, None, :] * self.steps  # (B, 1, H, 2)
        return base + offsets, logits


class GruMlp(TorchModel):
    """GRU encoder over every agent, mean-pooled context, MLP decoder; K = 6."""

    name = "gru_mlp"
    modes = MODES
    # module_outputs is LOGITS by default (`mpbench.core.contract`): `predict` takes their
    # softmax, and `mpbench train` needs logits for its mode-ranking loss.

    def __init__(
        self, task: Task = DEFAULT_TASK, hidden: int = 64, width: int = 128, seed: int = 0
    ):
        # Every keyword goes to `config`, which a checkpoint records and rebuilds the model from.
        super().__init__(task, hidden=hidden, width=width, seed=seed)

    def build(self) -> nn.Module:
        c = self.config
        return GruMlpNet(c["hidden"], c["width"], self.modes, self.task.horizon)

    def encode(self, scenes: list[Scene], maps: MapLookup | None = None) -> Batch:
        """Scenes -> the module's inputs, each in its focal agent's frame (maps unused)."""
        tracks = encode_tracks(scenes, self.task)  # traj, agent_mask, frames, targets
        target = valid = None
        if tracks.target is not None:  # scenes with a future: training and validation
            target, valid = as_tensors(tracks.target, tracks.target_valid)
        inputs = as_tensors(tracks.traj, tracks.agent_mask)
        return Batch(inputs, tracks.origin, tracks.heading, target, tracks.scene_ids, valid)

    def example_inputs(self, n_agents: int) -> tuple[Tensor, ...]:
        """The inputs of one made-up scene of `n_agents` agents (B = 1), shaped as `encode`'s:
        what the complexity and latency suites count and time at each agent count."""
        xy, valid = example_tracks(n_agents, self.task)
        return as_tensors(track_channels(xy, valid), valid.any(axis=-1))


@register_model(family="user", input_kind="Traj.", modes=MODES)
def gru_mlp(task: Task = DEFAULT_TASK, **kw) -> GruMlp:
    """GRU encoder + MLP decoder (an example plug-in, K=6): mean-pooled agents, six modes."""
    # `create` loads `checkpoint=PATH` if given (`--checkpoint`, `--checkpoints DIR`), else
    # starts from random weights with a RandomWeightsWarning (no weights ship with the package).
    return GruMlp.create(task, **kw)
