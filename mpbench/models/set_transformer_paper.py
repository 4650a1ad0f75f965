"""The paper's own Set Transformer configuration (Sec. 3.2.2 and its public class); K = 3 modes.

mpbench's `set_transformer` (`mpbench.models.set_transformer`) is a sound 6-mode reading of the
paper; this is the configuration the authors trained and counted: the class `TrajectoryGenerator`
of `social_set_transformer_mm.py` in their public repository (Cram3r95/mapfe4mp; at commit 9fc8145
its trainer builds it with its defaults: 3 outputs, width 64, 8 inducing points, 4 heads, 20
observed and 30 predicted steps), rewritten on `mpbench.models.blocks` from its layer shapes.

`set_transformer_paper` (input "Traj."), 100,605 parameters with the defaults, the class's own
count (at Argoverse 2's task, T = 50 and H = 60, the first ISAB reads 2 T = 100 values and the
head gives 2 H = 120 per mode):
  1. one token per agent: its 2 T = 40 observed displacements (the velocity channels dx, dy of
     `mpbench.models.features`, metres per step in the focal frame, 0 where not observed)
     straight into the first ISAB(40 -> 64; 8 inducing points, 4 heads): 29,184 parameters;
  2. Linear(2, 64) of each agent's last observed position (focal frame, tens of metres) added to
     the first ISAB's output (192), then the second ISAB(64 -> 64): 33,792;
  3. decoder: k = 3 learnable seeds, each plus the focal agent's encoded token, attend to the
     encoded agents (PMA, padding masked: 16,832), then one SAB across the 3 modes (16,640);
  4. heads: Linear(64, 2 H = 60) per mode -> H displacements whose running sum is the trajectory
     (3,900); Linear(64, 1) per mode -> its logit (65; softmax -> confidences in `predict`).
Each MAB is four Linear layers (q from the queries' width, k and v from the keys', o 64 -> 64);
the sum of the layers' weights and biases above is the class's, layer for layer.

Deviations from the authors' class (and why):
- The class declares a Linear(2, 64) `emb` ("from x|y to dim_hidden") that its forward never
  calls: its 192 parameters are in the 100,605 but do nothing. Here the same layer is used, on
  the agents' last observed positions (step 2): displacement tokens alone do not say where the
  other agents are, and an unused layer would be counted but never trained, exported or timed.
- The decoder's queries are the seeds plus the focal agent's encoded token (no parameters); the
  class pooled over all agents with no notion of which one to predict, which mpbench's contract
  (a prediction for the scene's focal agent) cannot use. The focal agent is agent 0 of inputs in
  its own frame (the class read displacements in the data's frame, the target picked by an index
  after the network).
- Attention is scaled by 1/sqrt(d_head), not 1/sqrt(d_model); padding is masked, so scenes are
  batched instead of looped over one by one; no dropout (the class's MAB drops 10 % of its
  projections in training); torch's default initialisation (the authors' trainer re-initialised
  the Linear weights with Kaiming normal).
- Trained with `mpbench train`'s recipe, as every shipped model is, not the authors' trainer.
"""

from __future__ import annotations

from torch import Tensor, nn

from mpbench.core.contract import MapLookup
from mpbench.core.scene import Scene
from mpbench.core.task import DEFAULT_TASK, Task
from mpbench.models.base import Batch, TorchModel
from mpbench.models.blocks import ISAB, PMA, SAB
from mpbench.models.features import CHANNELS, POS_SCALE
from mpbench.models.lstm_mhsa import encode_batch, example_batch
from mpbench.models.registry import register_model

#: The channels of `features.CHANNELS` the model reads: positions, displacements, validity.
_XY = slice(CHANNELS.index("x"), CHANNELS.index("y") + 1)
_DXY = slice(CHANNELS.index("dx"), CHANNELS.index("dy") + 1)
_VALID = CHANNELS.index("valid")


def last_positions(traj: Tensor) -> Tensor:
    """traj (B, A, T, 6) -> (B, A, 2): each agent's position at its last valid observed step
    (0 for an agent with none, padding). Elementwise, a cumulative sum and a sum: no
    data-dependent shapes, so it traces and exports with a dynamic agent count."""
    valid = traj[..., _VALID]
    seen = valid.cumsum(dim=-1)
    last = valid * (seen == seen[..., -1:]).to(valid.dtype)  # 1 at the last valid step only
    return (traj[..., _XY] * last[..., None]).sum(dim=-2)


class SetTransformerPaperNet(nn.Module):
    """forward(traj (B, A, t_obs, 6), agent_mask (B, A) bool) ->
    (trajectories (B, K, horizon, 2), logits (B, K))."""

    def __init__(self, dim: int, heads: int, inducing: int, modes: int, t_obs: int, horizon: int):
        super().__init__()
        self.horizon = horizon
        self.encoder = nn.ModuleList(
            [ISAB(2 * t_obs, dim, heads, inducing), ISAB(dim, dim, heads, inducing)]
        )
        self.position = nn.Linear(2, dim)
        self.pma = PMA(dim, heads, modes)
        self.sab = SAB(dim, dim, heads)
        self.traj_head = nn.Linear(dim, 2 * horizon)
        self.score_head = nn.Linear(dim, 1)

    def forward(self, traj: Tensor, agent_mask: Tensor):
        tok = self.encoder[0](traj[..., _DXY].flatten(2), agent_mask)  # (B, A, dim)
        tok = tok + self.position(last_positions(traj) * POS_SCALE)
        tok = self.encoder[1](tok, agent_mask)
        q = self.sab(self.pma(tok, agent_mask, offset=tok[:, :1]))  # (B, K, dim)
        disp = self.traj_head(q).unflatten(-1, (self.horizon, 2))
        return disp.cumsum(dim=2), self.score_head(q)[..., 0]


class SetTransformerPaper(TorchModel):
    """The authors' Set Transformer configuration: 3 modes, width 64, 8 inducing points, 4 heads."""

    name = "set_transformer_paper"
    modes = 3

    def __init__(
        self,
        task: Task = DEFAULT_TASK,
        dim: int = 64,
        heads: int = 4,
        inducing: int = 8,
        seed: int = 0,
    ):
        super().__init__(task, dim=dim, heads=heads, inducing=inducing, seed=seed)

    def build(self) -> nn.Module:
        c = self.config
        return SetTransformerPaperNet(
            c["dim"], c["heads"], c["inducing"], self.modes, self.task.t_obs, self.task.horizon
        )

    def encode(self, scenes: list[Scene], maps: MapLookup | None = None) -> Batch:
        return encode_batch(scenes, maps, None, self.task)

    def example_inputs(self, n_agents: int) -> tuple[Tensor, ...]:
        return example_batch(n_agents, None, self.task)


@register_model(family="ours", input_kind="Traj.", modes=3)
def set_transformer_paper(task: Task = DEFAULT_TASK, **kw) -> SetTransformerPaper:
    """Set Transformer as the paper's code configures it (K=3, width 64, 8 inducing, 4 heads)."""
    return SetTransformerPaper.create(task, **kw)
