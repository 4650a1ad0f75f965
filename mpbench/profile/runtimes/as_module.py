"""A prepared runtime in a torch model's place, so that the model's own `predict` (its `encode`
and decoding) runs through it: `through_engine(model, engine)`.

The module in the model's place counts its calls and compares its first call's outputs with the
model's own (fp32, eager) module on the same inputs, so that a variant can be refused when its
rows would be the model's own: a `predict` that never calls `self.module` (`calls` 0), or a
runtime whose outputs are bit-identical to eager's (`identical`).
"""

from __future__ import annotations

import copy

import torch
from torch import Tensor, nn

from mpbench.profile.runtimes.engine import Engine


class EngineModule(nn.Module):
    """`forward(*inputs)` -> `engine(*inputs)`: (traj, logits) as CPU tensors. `calls` counts
    the calls; `identical` says whether the first call's outputs equal `reference`'s (None
    before a call, or without a reference)."""

    def __init__(self, engine: Engine, reference: nn.Module | None = None):
        super().__init__()
        self.engine = engine
        self.calls = 0
        self.identical: bool | None = None
        # not a submodule: the model's own, kept out of this module's state and parameters
        self.__dict__["reference"] = reference

    def forward(self, *inputs: Tensor) -> tuple[Tensor, Tensor]:
        out = self.engine(*inputs)
        self.calls += 1
        if self.calls == 1 and self.reference is not None:
            with torch.inference_mode():
                ref = self.reference(*inputs)
            self.identical = all(
                torch.equal(a.cpu(), b.cpu()) for a, b in zip(out, ref, strict=True)
            )
        return out


def through_engine(model, engine: Engine):
    """A shallow copy of torch model `model` whose `module` is `engine`: the same encoding,
    decoding and task, the module's outputs from the runtime (compared with `model.module`'s
    at the first call: `EngineModule`)."""
    proxy = copy.copy(model)
    proxy.module = EngineModule(engine, reference=model.module)
    return proxy
