"""Inputs for the latency profilers: batches of a model's example scene, the axes that follow the
agent count, seeded random inputs with padding (for ONNX parity), and synthetic scenes of exactly
N agents and of a task's length (for the numpy baselines, which only have `predict`). A torch
model's example inputs are of its own task (`model.task`).

The agent axes are found from the contract alone: the dims that differ between
`example_inputs(n)` and `example_inputs(n + 1)`. For VectorNet that is the polyline axis P = N +
its map polylines, which moves with N all the same; a model whose `example_inputs` take
`n_polylines` (`reads_map_polylines`) has that second axis of cost, and P moves with it too, so
an export with P dynamic serves every map size.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mpbench.core.errors import MpbenchError

if TYPE_CHECKING:
    from torch import Tensor

    from mpbench.core.scene import Scene
    from mpbench.core.task import Task
    from mpbench.data.bulk import LoadOptions


@dataclass(frozen=True)
class InputSettings:
    """Defaults of this module."""

    probe_agents: int = 16  #: agent count at which the agent axes are probed (and n + 1)
    pad_fraction: float = 0.25  #: share of trailing agent slots `randomised` masks out
    noise_scale: float = 1.0  #: noise std in units of each channel's std in the example


SETTINGS = InputSettings()


def batched(inputs: tuple[Tensor, ...], batch: int) -> tuple[Tensor, ...]:
    """B = 1 inputs -> the same scene repeated `batch` times along axis 0 (contiguous copies),
    for throughput in scenes per second."""
    if batch < 1:
        raise ValueError(f"batch must be at least 1, got {batch}")
    for i, t in enumerate(inputs):
        if t.ndim == 0 or t.shape[0] != 1:
            raise ValueError(f"input {i} has shape {tuple(t.shape)}, not a batch of one scene")
    return tuple(t.repeat(batch, *([1] * (t.ndim - 1))) for t in inputs)


def agent_axes(
    model, n_agents: int = SETTINGS.probe_agents, n_polylines: int | None = None
) -> tuple[tuple[int, ...], ...]:
    """Per input of `model.example_inputs`, the axes whose size changes with the agent count
    (compared at `n_agents` and `n_agents + 1`, with `n_polylines` map polylines for a map
    reader where given). MpbenchError if no input changes at all."""
    name = getattr(model, "name", type(model).__name__)
    more = {} if n_polylines is None else {"n_polylines": n_polylines}
    a, b = model.example_inputs(n_agents, **more), model.example_inputs(n_agents + 1, **more)
    if len(a) != len(b) or any(x.ndim != y.ndim for x, y in zip(a, b, strict=True)):
        raise MpbenchError(f"model {name}: example_inputs change rank with the agent count")
    axes = tuple(
        tuple(i for i, (p, q) in enumerate(zip(x.shape, y.shape, strict=True)) if p != q)
        for x, y in zip(a, b, strict=True)
    )
    if not any(axes):
        raise MpbenchError(f"model {name}: no input of example_inputs changes with the agents")
    return axes


def map_axes(model, n_agents: int = SETTINGS.probe_agents) -> tuple[tuple[int, ...], ...]:
    """Per input, the axes whose size changes with the map's polylines (for a model that reads
    them, `reads_map_polylines`; otherwise none): compared at its example's map and one more."""
    if not reads_map_polylines(model):
        return tuple(() for _ in model.example_inputs(n_agents))
    a = model.example_inputs(n_agents)
    more = encoded_polylines(model, a)
    b = model.example_inputs(n_agents, n_polylines=(more or 0) + 1)
    return tuple(
        tuple(i for i, (p, q) in enumerate(zip(x.shape, y.shape, strict=True)) if p != q)
        for x, y in zip(a, b, strict=True)
    )


def dynamic_axes(model, n_agents: int = SETTINGS.probe_agents) -> tuple[tuple[int, ...], ...]:
    """Per input, the axes that follow the agent count or the map's size: what an export keeps
    dynamic."""
    agents, maps = agent_axes(model, n_agents), map_axes(model, n_agents)
    return tuple(tuple(sorted(set(a) | set(m))) for a, m in zip(agents, maps, strict=True))


def randomised(
    inputs: tuple[Tensor, ...],
    axes: tuple[tuple[int, ...], ...],
    seed: int = 0,
    settings: InputSettings = SETTINGS,
) -> tuple[Tensor, ...]:
    """Inputs of the same shapes with random content: floats get seeded Gaussian noise scaled
    per last-axis channel by that channel's std in `inputs` (so every channel keeps its range);
    boolean masks are kept but their trailing `pad_fraction` of agent slots (along `axes`, the
    first slot always kept) are set False, so padding is exercised too."""
    import torch

    rng = np.random.default_rng(seed)
    out = []
    for t, ax in zip(inputs, axes, strict=True):
        x = t.detach().numpy().copy()
        if x.dtype == np.bool_:
            for a in ax:
                n = x.shape[a]
                pad = int(n * settings.pad_fraction)
                if pad:
                    index = [slice(None)] * x.ndim
                    index[a] = slice(n - pad, n)
                    x[tuple(index)] = False
        elif np.issubdtype(x.dtype, np.floating):
            std = x.reshape(-1, x.shape[-1]).std(axis=0) if x.ndim else x.std()
            noise = rng.standard_normal(x.shape) * settings.noise_scale * std
            x = (x + noise).astype(x.dtype)
        out.append(torch.from_numpy(x))
    return tuple(out)


def scenes_of(
    n_agents: int,
    count: int,
    seed: int = 0,
    options: LoadOptions | None = None,
    task: Task | None = None,
) -> list[Scene]:
    """`count` synthetic scenes of exactly `n_agents` agents (the source
    `synthetic:agents=N,scenes=M,seed=S`, every split) generated for `task` (None: that of
    `options`, else the source's own), cached like any load."""
    from dataclasses import replace

    from mpbench.data.bulk import LoadOptions
    from mpbench.data.sources import load_source

    spec = f"synthetic:agents={n_agents},scenes={count},seed={seed}"
    options = options or LoadOptions(progress=False)
    if task is not None:
        options = replace(options, task=task)
    scenes = load_source(spec, "all", options).scenes
    if len(scenes) != count:
        raise MpbenchError(f"{spec}: got {len(scenes)} scenes, not {count}")
    return scenes


def reads_map_polylines(model) -> bool:
    """Whether `model.example_inputs` takes `n_polylines` (map polylines in the scene): the
    models that read a map as polylines, whose cost has that second axis."""
    import inspect

    fn = getattr(model, "example_inputs", None)
    if fn is None:
        return False
    try:
        return "n_polylines" in inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False


def encoded_polylines(model, inputs: tuple[Tensor, ...]) -> int | None:
    """Map polylines in a map-reading model's own encoded inputs (its `map_polylines_in`);
    None for a model that reads no map polylines."""
    count = getattr(model, "map_polylines_in", None)
    if not reads_map_polylines(model) or count is None:
        return None
    return int(count(inputs))
