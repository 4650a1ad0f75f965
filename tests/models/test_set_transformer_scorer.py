"""The Set Transformer's score head options (issue 33, item 1): what each `scorer` reads, the
gradient paths `detach_scores` and the end points leave, and checkpoints written before them."""

from __future__ import annotations

import pytest
import torch

from mpbench.core.errors import MpbenchError
from mpbench.models.registry import create_model
from mpbench.models.set_transformer import (
    ENDPOINT_SCORERS,
    GOAL_SCORERS,
    SCORERS,
    TRAJECTORY_SCORERS,
)

MODELS = ("set_transformer", "set_transformer_goals")
AGENTS = 5


def _model(name: str, **kw):
    return create_model(name, pretrained=False, **kw)


def _grads(module, inputs) -> dict[str, torch.Tensor | None]:
    """Each parameter's gradient of the logits' sum (None: the logits do not depend on it)."""
    module.zero_grad(set_to_none=True)
    _, logits = module(*inputs)
    logits.sum().backward()
    return {n: p.grad for n, p in module.named_parameters()}


def _moved(grad: torch.Tensor | None) -> bool:
    return grad is not None and bool(grad.abs().sum() > 0)


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("scorer", SCORERS)
def test_each_scorer_builds_and_gives_one_finite_logit_per_mode(name, scorer):
    if scorer in GOAL_SCORERS and name == "set_transformer":
        with pytest.raises(MpbenchError, match=f"scorer '{scorer}' reads goal points"):
            _model(name, scorer=scorer)
        return
    model = _model(name, scorer=scorer)
    trajs, logits = model.module(*model.example_inputs(AGENTS))
    assert trajs.shape == (1, 6, 30, 2) and logits.shape == (1, 6)
    assert torch.isfinite(logits).all() and model.config["scorer"] == scorer


@pytest.mark.parametrize("task", ["av1", "av2"])
def test_the_trajectory_scorer_reads_every_step_of_each_mode_through_two_wide_layers(task):
    """Its head: Linear(2 dim + 2 H, 2 dim), ReLU, Linear(2 dim, 2 dim), ReLU, Linear(2 dim, 1);
    a mode's logit moves when one of its middle steps does (not only its end point)."""
    model = _model("set_transformer", scorer="focal_query_trajectory", task=task)
    dim, horizon = model.config["dim"], model.task.horizon
    shapes = [tuple(p.shape) for p in model.module.score_head.parameters()]
    assert shapes == [(2 * dim, 2 * dim + 2 * horizon), (2 * dim,), (2 * dim, 2 * dim),
                      (2 * dim,), (1, 2 * dim), (1,)]  # fmt: skip
    net, q, focal = model.module, torch.randn(1, 6, dim), torch.randn(1, 1, dim)
    trajs = torch.randn(1, 6, horizon, 2)
    moved = trajs.clone()
    moved[0, 2, horizon // 2] += 1.0  # mode 2's middle step
    before, after = net.scores(q, focal, trajs, None), net.scores(q, focal, moved, None)
    assert torch.equal(before[0, [0, 1, 3, 4, 5]], after[0, [0, 1, 3, 4, 5]])
    assert not torch.equal(before[0, 2], after[0, 2])


def test_an_unknown_scorer_is_one_line_naming_the_choices():
    with pytest.raises(MpbenchError, match="scorer must be one of linear, mlp, endpoint"):
        _model("set_transformer", scorer="nope")


@pytest.mark.parametrize("scorer", SCORERS)
def test_end_points_enter_the_score_detached_and_only_where_named(scorer):
    """An end-point or trajectory scorer's logits change when the trajectories move (it reads
    them), and give the trajectory head no gradient (the ranking does not move the modes)."""
    model = _model("set_transformer_goals", scorer=scorer)
    module, inputs = model.module, model.example_inputs(AGENTS)
    with torch.no_grad():
        before = module(*inputs)[1].clone()
        module.traj_head.bias.add_(1.0)  # every mode's end point moves
        after = module(*inputs)[1]
    reads = scorer in ENDPOINT_SCORERS + TRAJECTORY_SCORERS
    assert (not torch.equal(before, after)) == reads
    assert not _moved(_grads(module, inputs)["traj_head.weight"])


@pytest.mark.parametrize("scorer", SCORERS)
def test_detached_scores_train_the_score_head_alone(scorer):
    """With detach_scores the ranking's gradient stops at the score head; without, it reaches
    the encoder (the token embedding) through the queries or the focal token."""
    inputs = None
    for detach in (False, True):
        model = _model("set_transformer_goals", scorer=scorer, detach_scores=detach)
        inputs = inputs or model.example_inputs(AGENTS)
        grads = _grads(model.module, inputs)
        assert all(_moved(g) for n, g in grads.items() if n.startswith("score_head."))
        assert _moved(grads["token.weight"]) != detach
        reads_query = scorer not in ("focal_endpoint", "focal_goal_endpoint")
        assert _moved(grads["goal_embed.0.weight"]) == (not detach and reads_query)


def test_the_goal_scorer_reads_the_goal_nearest_each_end_point():
    """focal_goal_endpoint's logits move when the goal nearest a mode's end point moves and not
    when a goal nearest none moves (it reads the offset to the nearest goal and its distance)."""
    module = _model("set_transformer_goals", scorer="focal_goal_endpoint").module
    torch.manual_seed(0)
    dim = module.token.out_features
    q, focal = torch.zeros(1, 6, dim), torch.randn(1, 1, dim)  # it reads no query
    trajs = torch.randn(1, 6, 30, 2) * 10  # m
    goals = trajs[:, :1, -1].expand(1, 32, 2) + 1e4  # (1, G, 2): nearest to no mode ...
    goals = goals.clone()
    goals[0, 0] = trajs[0, 0, -1] + 0.5  # ... but goal 0, the nearest of every mode
    with torch.no_grad():
        base = module.scores(q, focal, trajs, goals)
        far, near = goals.clone(), goals.clone()
        far[0, 1] += 10.0
        near[0, 0] += 0.5
        assert torch.equal(module.scores(q, focal, trajs, far), base)
        assert (module.scores(q, focal, trajs, near) != base).all()


def test_checkpoints_written_before_the_options_load_as_the_linear_scorer(tmp_path):
    old = _model("set_transformer", scorer="linear", detach_scores=False)
    path = old.save_checkpoint(tmp_path / "old.pt")
    ckpt = torch.load(path, weights_only=True)
    for key in ("scorer", "detach_scores"):
        del ckpt["config"][key]
    torch.save(ckpt, path)
    loaded = create_model("set_transformer", checkpoint=path)
    assert loaded.config["scorer"] == "linear" and loaded.config["detach_scores"] is False
    inputs = old.example_inputs(AGENTS)
    assert torch.equal(loaded.module(*inputs)[1], old.module(*inputs)[1])


@pytest.mark.parametrize("name", MODELS)
def test_the_augment_layout_is_the_derived_one_with_turns_as_configured(name):
    from dataclasses import replace

    from mpbench.train.augment import layout_of

    for turns in (True, False):
        model = _model(name, quarter_turns=turns)
        derived = layout_of(None, model.example_inputs(AGENTS))
        assert derived.quarter_turns  # a model that says nothing keeps the turns
        got = layout_of(model, model.example_inputs(AGENTS))
        assert got == replace(derived, quarter_turns=turns)


@pytest.mark.parametrize("name", MODELS)
def test_the_default_recipe_scores_each_mode_from_the_focal_token_and_its_end_point(name):
    """The fix (results/st_ranking_ablation/): a Linear on the mode's query ranked no better than
    chance; an MLP on the query and the mode's end point ranks, and one on the focal agent's
    token and the end point ranks best (round 3; older checkpoints: the legacy test above)."""
    model = _model(name)
    assert isinstance(model.module.score_head, torch.nn.Sequential)
    assert model.module.score_head[0].in_features == model.config["dim"] + 2
    assert (model.config["scorer"], model.config["detach_scores"]) == ("focal_endpoint", False)
