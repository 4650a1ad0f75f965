"""A prepared runtime in a torch model's place, so that the model's own `predict` (its `encode`
and decoding) runs through it: `through_engine(model, engine)`."""

from __future__ import annotations

import copy

from torch import Tensor, nn

from mpbench.profile.runtimes.engine import Engine


class EngineModule(nn.Module):
    """`forward(*inputs)` -> `engine(*inputs)`: (traj, logits) as CPU tensors."""

    def __init__(self, engine: Engine):
        super().__init__()
        self.engine = engine

    def forward(self, *inputs: Tensor) -> tuple[Tensor, Tensor]:
        return self.engine(*inputs)


def through_engine(model, engine: Engine):
    """A shallow copy of torch model `model` whose `module` is `engine`: the same encoding,
    decoding and task, the module's outputs from the runtime."""
    proxy = copy.copy(model)
    proxy.module = EngineModule(engine)
    return proxy
