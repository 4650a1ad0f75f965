"""Closed-form MAC counts of the built-in torch models, from their configs and N.

Each form reads the model's `config` (the sizes its module is built from) and its task (T =
`task.t_obs` observed steps in, H = `task.horizon` steps out), and returns MACs per component, under
the package's convention (matrix products only). They are written from the architectures in
`mpbench/models/` and `baselines/vectornet.py`, independently of any tracer, so the counters
can be checked against them. B = 1 scene of N agents, as `example_inputs(N)` builds it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from mpbench.core.errors import MpbenchError
from mpbench.profile.counting.count import MacCount, model_name
from mpbench.profile.counting.rules import attention_macs, linear_layer_macs, lstm_layer_macs

#: form(model, n_agents, n_polylines) -> {component: MACs}; n_polylines None: the example's.
AnalyticForm = Callable[[Any, int, "int | None"], dict[str, int]]
_FORMS: dict[str, AnalyticForm] = {}

#: Agent features per observed step (x, y, dx, dy, valid) the trajectory models embed.
STEP_FEATURES = 5


def register_analytic(model: str) -> Callable[[AnalyticForm], AnalyticForm]:
    """Register `form(model, n_agents, n_polylines) -> {component: MACs}` for the registry name
    `model` (n_polylines: map polylines for map readers, None the example's default)."""

    def add(fn: AnalyticForm) -> AnalyticForm:
        _FORMS[model] = fn
        return fn

    return add


def analytic_models() -> list[str]:
    return sorted(_FORMS)


def analytic_count(model: Any, n_agents: int, n_polylines: int | None = None) -> MacCount:
    """The "analytic" count of a model with a registered closed form, on a scene of `n_agents`
    agents and (map readers) `n_polylines` map polylines (None: `example_inputs`' default)."""
    name = model_name(model)
    form = _FORMS.get(name)
    if form is None:
        raise MpbenchError(
            f"{name}: no analytic MAC count (those with one: {', '.join(analytic_models())})"
        )
    parts = {k: int(v) for k, v in form(model, n_agents, n_polylines).items()}
    return MacCount(
        counter="analytic",
        n_agents=n_agents,
        macs=sum(parts.values()),
        by_op=parts,
        model=name,
        note="closed form from the model's config (mpbench.profile.counting.analytic)",
    )


def mab_macs(q_rows: int, k_rows: int, dim_q: int, dim_k: int, dim: int) -> dict[str, int]:
    """A multihead attention block (blocks.MAB / MultiHeadAttention): q, k, v projections,
    scores, weighted values, output projection (on every query row)."""
    return {
        "projections": linear_layer_macs(q_rows, dim_q, dim)
        + 2 * linear_layer_macs(k_rows, dim_k, dim)
        + linear_layer_macs(q_rows, dim, dim),
        "attention": attention_macs(q_rows, k_rows, dim),
    }


def _prefixed(prefix: str, parts: dict[str, int]) -> dict[str, int]:
    return {f"{prefix} {k}": v for k, v in parts.items()}


def _lstm_mhsa(model: Any, n: int, n_polylines: int | None = None) -> dict[str, int]:
    c = model.config
    h, e = c["hidden"], c["embed"]
    t, horizon = model.task.t_obs, model.task.horizon
    out = {
        "input embedding": linear_layer_macs(n * t, STEP_FEATURES, e),
        "encoder LSTM": lstm_layer_macs(t, n, e, h),
        "social attention projections": 4 * linear_layer_macs(n, h, h),
        "social attention scores and values": attention_macs(n, n, h),
    }
    parts = 2
    if model.goals:
        g = c["n_goals"]
        parts = 3
        out["goal embedding"] = linear_layer_macs(g, 2, h) + linear_layer_macs(g, h, h)
        out.update(_prefixed("goal attention", mab_macs(1, g, h, h, h)))
    out["context"] = linear_layer_macs(1, parts * h, h)
    out["decoder step embedding"] = linear_layer_macs(horizon, 2, e)
    out["decoder LSTMCell"] = lstm_layer_macs(horizon, 1, e, h)
    out["decoder output"] = linear_layer_macs(horizon, h, 2)
    return out


def _set_transformer(model: Any, n: int, n_polylines: int | None = None) -> dict[str, int]:
    c = model.config
    d, m, k = c["dim"], c["inducing"], model.modes
    out = {"token embedding": linear_layer_macs(n, STEP_FEATURES * model.task.t_obs, d)}
    for b in range(c["blocks"]):
        out.update(_prefixed(f"ISAB {b} inducing->agents", mab_macs(m, n, d, d, d)))
        out.update(_prefixed(f"ISAB {b} agents->inducing", mab_macs(n, m, d, d, d)))
    if model.goals:
        g = c["n_goals"]
        out["goal embedding"] = linear_layer_macs(g, 2, d) + linear_layer_macs(g, d, d)
        out.update(_prefixed("goal MAB", mab_macs(k, g, d, d, d)))
    out.update(_prefixed("PMA", mab_macs(k, n, d, d, d)))
    out.update(_prefixed("SAB", mab_macs(k, k, d, d, d)))
    out["trajectory head"] = linear_layer_macs(k, d, 2 * model.task.horizon)
    out["score head"] = _score_head(c.get("scorer", "linear"), k, d)
    return out


def _score_head(scorer: str, k: int, d: int) -> int:
    """`set_transformer`'s score head on k modes: "linear" a Linear(d, 1) per mode, else an MLP
    Linear(w, d) -> Linear(d, 1), w = d (the query or the focal token) + 2 for the end point."""
    if scorer == "linear":
        return linear_layer_macs(k, d, 1)
    width = d + 2 * (scorer in ("endpoint", "focal_endpoint"))
    return linear_layer_macs(k, width, d) + linear_layer_macs(k, d, 1)


def _set_transformer_paper(model: Any, n: int, n_polylines: int | None = None) -> dict[str, int]:
    """`set_transformer_paper`: the first ISAB reads 2 T displacements per agent, a position
    embedding joins its output, then one ISAB, PMA, SAB and the heads as `set_transformer`'s."""
    c = model.config
    d, m, k, tokens = c["dim"], c["inducing"], model.modes, 2 * model.task.t_obs
    out = _prefixed("ISAB 0 inducing->agents", mab_macs(m, n, d, tokens, d))
    out.update(_prefixed("ISAB 0 agents->inducing", mab_macs(n, m, tokens, d, d)))
    out["position embedding"] = linear_layer_macs(n, 2, d)
    out.update(_prefixed("ISAB 1 inducing->agents", mab_macs(m, n, d, d, d)))
    out.update(_prefixed("ISAB 1 agents->inducing", mab_macs(n, m, d, d, d)))
    out.update(_prefixed("PMA", mab_macs(k, n, d, d, d)))
    out.update(_prefixed("SAB", mab_macs(k, k, d, d, d)))
    out["trajectory head"] = linear_layer_macs(k, d, 2 * model.task.horizon)
    out["score head"] = linear_layer_macs(k, d, 1)
    return out


def vectornet_polylines(model: Any, n: int, n_polylines: int | None = None) -> int:
    """Polylines P of `example_inputs(n, n_polylines)`: one per agent (every made-up agent has a
    valid point) and `n_polylines` lanes (None: `example_map_polylines`)."""
    lanes = model.config["example_map_polylines"] if n_polylines is None else n_polylines
    return n + lanes


def _vectornet(model: Any, n: int, n_polylines: int | None = None) -> dict[str, int]:
    c = model.config
    h, p, k = c["hidden"], vectornet_polylines(model, n, n_polylines), model.modes
    rows = p * model.task.t_obs  # a polyline has one vector per observed step
    features = model.module.subgraph[0].lin.in_features  # 9 values per vector
    widths = [features] + [2 * h] * (c["layers"] - 1)
    out = {f"subgraph layer {i}": linear_layer_macs(rows, w, h) for i, w in enumerate(widths)}
    out["global attention projections"] = linear_layer_macs(1, 2 * h, h) + 2 * linear_layer_macs(
        p, 2 * h, h
    )
    out["global attention scores and values"] = attention_macs(1, p, h)
    per_mode = 2 * model.task.horizon + 1
    context = 3 * h + 2 * c["focal_steps"]  # + the focal agent's own steps it reads
    if c["mode_queries"]:  # the shared layer once, then an MLP on each mode's query
        out["head"] = linear_layer_macs(1, context, h) + linear_layer_macs(k, h, h)
        out["head"] += linear_layer_macs(k, h, per_mode)
    else:
        out["head"] = linear_layer_macs(1, context, h) + linear_layer_macs(1, h, k * per_mode)
    if c["score_endpoints"]:  # (context, end point) -> a logit, per mode
        out["mode scorer"] = linear_layer_macs(k, context + 2, h) + linear_layer_macs(k, h, 1)
    return out


for _name in ("lstm_mhsa", "lstm_mhsa_goals"):
    register_analytic(_name)(_lstm_mhsa)
for _name in ("set_transformer", "set_transformer_goals"):
    register_analytic(_name)(_set_transformer)
register_analytic("set_transformer_paper")(_set_transformer_paper)
register_analytic("vectornet")(_vectornet)
