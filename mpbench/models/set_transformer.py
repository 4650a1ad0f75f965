"""The paper's Set Transformer (Sec. 3.2.2), without and with goal points; K = 6 modes.

Both are made for a task (`mpbench.core.task.Task`): T = `task.t_obs` observed steps in, H =
`task.horizon` steps out; the token embedding and the trajectory head are sized by them. The
counts and sizes below are Argoverse 1's task (T = 20, H = 30, the default); Argoverse 2's (T =
50, H = 60) has 5 T = 250 values per token and 2 H = 120 outputs per mode.

`set_transformer` (input "Traj."), 116,029 parameters with the defaults:
  1. one token per agent: its observed window (`mpbench.models.features`: x, y, dx, dy, valid
     over T = 20 steps, scaled by `INPUT_SCALE`, 5 T = 100 values) -> Linear(100, 64); a learned
     64-d focal vector is added to the agent flagged focal;
  2. encoder: two ISAB blocks (width 64, 4 heads, 8 inducing points; key padding mask), linear
     in the number of agents and invariant to their order;
  3. decoder: k = 6 learnable seeds, each plus the focal agent's encoded token, attend to the
     encoded agents (PMA, padding masked), then one SAB across the 6 modes;
  4. heads: Linear(64, 2 H = 60) per mode -> H displacements whose running sum is the trajectory;
     an MLP Linear(64 + 2, 64) + ReLU + Linear(64, 1) on each mode's query and its own end point
     (detached, scaled by `POS_SCALE`) -> its logit (softmax -> confidences in `predict`;
     `scorer`, `SCORERS`).
`set_transformer_goals` (input "Map* + Traj."), 137,021 parameters: goal points (B, G, 2)
(`mpbench.models.goals.goal_points_batch`, G = 32 by default) -> Linear(2, 64) + ReLU + Linear(64,
64); the decoder's queries (seeds + focal token) first attend to the goal embeddings (a MAB: each
mode draws its own goal summary), then to the agents as above.

The mode ranking (issue 33; `results/st_ranking_ablation/`): the first recipe scored each mode by
a Linear on its query, and its most probable mode was no better than chance on real data (AV1
sample val top-1 0.15, K = 1 FDE 11.0 m against constant velocity's 7.2): its six probabilities
were all but equal (logits 0.12 apart), the head had not learnt even which mode wins most often.
A linear function of a mode's query cannot tell which of six similar forward modes fits the
scene; an MLP on the query and the mode's end point, as VectorNet's scorer reads its end points,
can (`scorer="endpoint"`: val top-1 0.40 ± 0.03, K = 1 FDE 6.2 m over 3 seeds), and one on the
focal agent's token and the mode's end point ranks better still (`scorer="focal_endpoint"`, the
default since the ablation's third round: 0.44 ± 0.01, 5.85 m; with goals 0.40-0.42 against
0.35 ± 0.02): the end points are what tell the modes apart, the scene what says which fits.
Checkpoints written before load as the Linear head they were trained with (`legacy_config`).
`quarter_turns=False` (never turned in training, as VectorNet) improves minFDE@6 on real data
(2.8 -> 2.3-2.6 m) but lowers top-1 (0.3): a choice, not the default. A ranking stage on a
trained model (`mpbench train --init CKPT --train-only score_head --model-arg
scorer=focal_query_trajectory --alpha 0 --beta 0 --gamma 0 --select-metric brier-minFDE`: a
wider head on the focal token, each mode's query and its whole trajectory, fitted alone) ranks
as VectorNet does on the AV1 sample's val part (top-1 0.45 / 0.47 with goals, K = 1 FDE 5.8 /
5.5 m): the recipe of `results/av1_sample/`.

Deviations from the paper and its public code (mapfe4mp `social_set_transformer_mm.py`,
~100.6 k parameters: a 40-d token of 20 displacements per agent, two ISAB of width 64, 4 heads,
8 inducing points, PMA then SAB, linear heads, softmax confidences):
- K = 6 modes, as the paper reports (the public code outputs 3).
- The focal agent is identifiable: every input is in its frame, it is agent 0 and carries a
  focal flag, and the decoder's queries are conditioned on its token. The public model pooled
  over all agents with no notion of which one to predict.
- Tokens carry positions, velocities and validity in the focal frame (100 values) through a
  Linear(100, 64), not 20 raw displacements (40 values) straight into the first ISAB.
- Trajectories are the running sum of 30 predicted displacements (the public head regressed 60
  values directly); attention is scaled by 1/sqrt(d_head), not 1/sqrt(d_model); padding is
  masked, so scenes are batched instead of looped over one by one.
- The paper uses prior knowledge as the decoder's queries "instead of the learnable vectors";
  here the goal embeddings are added to the seeds through a seeds -> goals attention block (the
  issue allows either): 32 goal queries would give 32 outputs, and 6 modes would then need a
  selection step the paper does not describe.
- No dropout (the public MAB drops 10 % of its projections in training).
- No layer normalisation, as the paper says (the blocks keep the residual connections of the
  Set Transformer's MAB, which the paper's "no residual connections" contradicts).
"""

from __future__ import annotations

from itertools import pairwise
from typing import ClassVar

import torch
from torch import Tensor, nn

from mpbench.core.contract import MapLookup
from mpbench.core.errors import MpbenchError
from mpbench.core.scene import Scene
from mpbench.core.task import DEFAULT_TASK, Task
from mpbench.models.base import Batch, TorchModel
from mpbench.models.blocks import ISAB, MAB, PMA, SAB
from mpbench.models.features import INPUT_SCALE, POS_SCALE
from mpbench.models.lstm_mhsa import encode_batch, example_batch
from mpbench.models.registry import register_model

#: What a mode's logit is computed from (the model argument `scorer`): "linear", a Linear on the
#: mode's query after the SAB (the first recipe); "mlp", an MLP (Linear, ReLU, Linear) on that
#: query; "endpoint", an MLP on the query and the mode's own end point; "focal_endpoint", an MLP on
#: the focal agent's encoded token and the mode's end point (VectorNet's scorer reads its context
#: and the end point); "focal_query_endpoint", an MLP on the focal token, the query and the end
#: point; "focal_goal_endpoint" (goal models only), an MLP on the focal token, the end point and
#: the offset from it to the nearest goal point and that distance (does the mode end where the
#: drivable area says one can); "focal_query_trajectory", a wider and deeper MLP (two hidden
#: layers of 2 dim) on the focal token, the query and the mode's whole trajectory (the head a
#: ranking stage fits on a trained model, `mpbench train --init CKPT --train-only score_head`:
#: a small head on the end point alone could not rank the modes of a model trained with mirror
#: images, `results/st_ranking_ablation/`). Trajectories and end points enter detached: the
#: ranking does not move them.
SCORERS = (
    "linear", "mlp", "endpoint", "focal_endpoint", "focal_query_endpoint", "focal_goal_endpoint",
    "focal_query_trajectory",
)  # fmt: skip
#: What each scorer reads: the mode's query (dim values), the focal agent's token (dim), the
#: mode's end point (2), the offset to the goal point nearest it and that distance (3), the
#: mode's whole trajectory (2 H).
QUERY_SCORERS = ("linear", "mlp", "endpoint", "focal_query_endpoint", "focal_query_trajectory")
FOCAL_SCORERS = (
    "focal_endpoint", "focal_query_endpoint", "focal_goal_endpoint", "focal_query_trajectory",
)  # fmt: skip
ENDPOINT_SCORERS = ("endpoint", "focal_endpoint", "focal_query_endpoint", "focal_goal_endpoint")
GOAL_SCORERS = ("focal_goal_endpoint",)
TRAJECTORY_SCORERS = ("focal_query_trajectory",)
#: The default: the best ranking of the ablation (`results/st_ranking_ablation/`, round 3).
DEFAULT_SCORER = "focal_endpoint"


class SetTransformerNet(nn.Module):
    """forward(traj (B, A, t_obs, 6), agent_mask (B, A) bool[, goals (B, G, 2)]) ->
    (trajectories (B, K, horizon, 2), logits (B, K))."""

    def __init__(
        self,
        dim: int,
        heads: int,
        inducing: int,
        modes: int,
        blocks: int,
        goals: bool,
        ln: bool,
        t_obs: int,
        horizon: int,
        scorer: str,
        detach_scores: bool,
    ):
        super().__init__()
        self.horizon, self.use_goals = horizon, goals
        self.scorer, self.detach_scores = scorer, detach_scores
        self.register_buffer("scale", torch.tensor(INPUT_SCALE), persistent=False)
        self.token = nn.Linear(5 * t_obs, dim)
        self.focal = nn.Parameter(torch.zeros(dim))
        self.encoder = nn.ModuleList([ISAB(dim, dim, heads, inducing, ln) for _ in range(blocks)])
        if goals:
            self.goal_embed = nn.Sequential(nn.Linear(2, dim), nn.ReLU(), nn.Linear(dim, dim))
            self.goal_mab = MAB(dim, dim, dim, heads, ln)
        self.pma = PMA(dim, heads, modes, ln)
        self.sab = SAB(dim, dim, heads, ln)
        self.traj_head = nn.Linear(dim, 2 * horizon)
        if scorer == "linear":
            self.score_head = nn.Linear(dim, 1)
        else:
            width = dim * ((scorer in QUERY_SCORERS) + (scorer in FOCAL_SCORERS))
            width += 2 * (scorer in ENDPOINT_SCORERS) + 3 * (scorer in GOAL_SCORERS)
            width += 2 * horizon * (scorer in TRAJECTORY_SCORERS)
            hidden = [2 * dim, 2 * dim] if scorer in TRAJECTORY_SCORERS else [dim]
            self.score_head = _mlp([width, *hidden, 1])

    def forward(self, traj: Tensor, agent_mask: Tensor, goals: Tensor | None = None):
        x = traj * self.scale
        tok = self.token(x[..., :5].flatten(2)) + x[..., 0, 5:6] * self.focal  # (B, A, dim)
        for block in self.encoder:
            tok = block(tok, agent_mask)
        q = self.pma.seeds + tok[:, :1]  # (B, K, dim): the modes' queries, focal-conditioned
        if self.use_goals:
            q = self.goal_mab(q, self.goal_embed(goals * POS_SCALE))
        q = self.sab(self.pma.mab(q, tok, agent_mask))
        trajs = self.traj_head(q).unflatten(-1, (self.horizon, 2)).cumsum(dim=2)
        return trajs, self.scores(q, tok[:, :1], trajs, goals)

    def scores(self, q: Tensor, focal: Tensor, trajs: Tensor, goals: Tensor | None) -> Tensor:
        """The modes' logits (B, K) from what `scorer` reads (`SCORERS`): the queries q (B, K,
        dim) and / or the focal token (B, 1, dim), detached with `detach_scores` (the ranking's
        gradient then trains the score head alone), the end points of trajs (detached) and the
        nearest of the goal points (B, G, 2) to each, or the whole trajectories (detached)."""
        parts = [focal.expand_as(q)] if self.scorer in FOCAL_SCORERS else []
        if self.scorer in QUERY_SCORERS:
            parts.append(q)
        if self.detach_scores:
            parts = [p.detach() for p in parts]
        end = trajs[:, :, -1].detach()  # (B, K, 2) m
        if self.scorer in ENDPOINT_SCORERS:
            parts.append(end * POS_SCALE)
        if self.scorer in TRAJECTORY_SCORERS:
            parts.append(trajs.detach().flatten(2) * POS_SCALE)
        if self.scorer in GOAL_SCORERS:
            offsets = goals[:, None] - end[:, :, None]  # (B, K, G, 2) m
            dist, nearest = (offsets**2).sum(-1).min(-1)  # (B, K)
            offset = offsets.gather(2, nearest[..., None, None].expand(-1, -1, 1, 2))[:, :, 0]
            parts += [offset * POS_SCALE, dist[..., None].sqrt() * POS_SCALE]
        return self.score_head(torch.cat(parts, dim=-1))[..., 0]


def _mlp(widths: list[int]) -> nn.Sequential:
    """Linear layers of `widths` (in, hidden..., out) with a ReLU between each two."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(pairwise(widths)):
        layers += [nn.Linear(a, b)] + ([nn.ReLU()] if i < len(widths) - 2 else [])
    return nn.Sequential(*layers)


class SetTransformer(TorchModel):
    """Set Transformer encoder (ISAB) and PMA / SAB decoder with 6 focal-conditioned seeds."""

    name = "set_transformer"
    modes = 6
    goals = False
    #: The values of the options that rebuild (and describe) the checkpoints written before
    #: they existed: the Linear score head on live queries, trained with quarter turns.
    legacy_config: ClassVar[dict] = {
        "scorer": "linear",
        "detach_scores": False,
        "quarter_turns": True,
    }

    def __init__(
        self,
        task: Task = DEFAULT_TASK,
        dim: int = 64,
        heads: int = 4,
        inducing: int = 8,
        blocks: int = 2,
        ln: bool = False,
        n_goals: int = 32,
        scorer: str = DEFAULT_SCORER,
        detach_scores: bool = False,
        quarter_turns: bool = True,
        seed: int = 0,
    ):
        if scorer not in SCORERS:
            raise MpbenchError(
                f"model {self.name!r}: scorer must be one of {', '.join(SCORERS)}, got {scorer!r}"
            )
        if scorer in GOAL_SCORERS and not self.goals:
            raise MpbenchError(f"model {self.name!r}: scorer {scorer!r} reads goal points")
        kw = dict(dim=dim, heads=heads, inducing=inducing, blocks=blocks, ln=ln, seed=seed,
                  scorer=scorer, detach_scores=bool(detach_scores),
                  quarter_turns=bool(quarter_turns))  # fmt: skip
        if self.goals:
            kw["n_goals"] = n_goals  # GoalSettings.n_goals; the module takes any G
        super().__init__(task, **kw)

    def build(self) -> nn.Module:
        c = self.config
        return SetTransformerNet(
            c["dim"],
            c["heads"],
            c["inducing"],
            self.modes,
            c["blocks"],
            goals=self.goals,
            ln=c["ln"],
            t_obs=self.task.t_obs,
            horizon=self.task.horizon,
            scorer=c["scorer"],
            detach_scores=c["detach_scores"],
        )

    def encode(self, scenes: list[Scene], maps: MapLookup | None = None) -> Batch:
        return encode_batch(scenes, maps, self.config.get("n_goals"), self.task)

    @property
    def augment_quarter_turns(self) -> bool:
        """For `mpbench train`'s augmentations (the layout the trainer reads off the inputs,
        `mpbench.train.augment.layout_of`): quarter turns only if `quarter_turns` (False: the
        trainer sets p_rotate to 0 and records it)."""
        return bool(self.config["quarter_turns"])

    def example_inputs(self, n_agents: int) -> tuple[Tensor, ...]:
        return example_batch(n_agents, self.config.get("n_goals"), self.task)


class SetTransformerGoals(SetTransformer):
    """Set Transformer whose decoder queries draw on goal-point embeddings."""

    name = "set_transformer_goals"
    goals = True


@register_model(family="ours", input_kind="Traj.", modes=6)
def set_transformer(task: Task = DEFAULT_TASK, **kw) -> SetTransformer:
    """Set Transformer (the paper's transformer, K=6): ISAB encoder, PMA + SAB decoder."""
    return SetTransformer.create(task, **kw)


@register_model(family="ours", input_kind="Map* + Traj.", modes=6, needs_map=True)
def set_transformer_goals(task: Task = DEFAULT_TASK, **kw) -> SetTransformerGoals:
    """Set Transformer + goals (K=6): goal embeddings condition the decoder's seed queries."""
    return SetTransformerGoals.create(task, **kw)
