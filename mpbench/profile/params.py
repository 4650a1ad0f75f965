"""`parameter_summary(model)`: what a model stores, in parameters or otherwise.

- Torch models: the numbers of module parameters (all, and those with requires_grad) and of
  buffer values (e.g. the non-persistent input scales); shared tensors are counted once.
- Nearest-neighbour models learn no parameters: they keep a bank of training trajectories
  (features and futures, searched at prediction time). Their `total` is 0, and the bank is
  reported apart, as `stored_values` (floats in the bank) and `stored_bytes`, with the number
  of trajectories in the note, so a table never mixes a bank with trained weights. Before
  `fit` the bank is empty and the note says so.
- Models with neither (constant velocity) have no parameters, and the note says so.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mpbench.core.contract import TorchPredictor


@dataclass(frozen=True)
class ParamSummary:
    """total / trainable: module parameters; buffers: buffer values; stored_values and
    stored_bytes: what a non-parametric model keeps from training (None when it keeps none)."""

    total: int
    trainable: int
    buffers: int
    note: str
    stored_values: int | None = None
    stored_bytes: int | None = None


def _torch_summary(module: Any) -> ParamSummary:
    params = list(module.parameters())  # deduplicated by torch
    total = sum(p.numel() for p in params)
    trainable = sum(p.numel() for p in params if p.requires_grad)
    buffers = sum(b.numel() for b in module.buffers())
    return ParamSummary(total, trainable, buffers, f"{total:,} module parameters")


def _bank_values(summary: dict) -> int:
    """Floats in a bank summary: trajectories x (features + targets), sub-banks summed."""
    if "features" in summary:
        return summary["trajectories"] * (summary["features"] + summary["targets"])
    return sum(_bank_values(s) for s in summary.values() if isinstance(s, dict))


def _bank_summary(model: Any) -> ParamSummary:
    try:
        bank = model.bank_summary()
    except RuntimeError:  # not fitted yet
        return ParamSummary(
            0,
            0,
            0,
            "no parameters; not fitted: fit (on the train split) fills its bank of "
            "training trajectories",
        )
    values = _bank_values(bank)
    note = (
        f"no parameters; a bank of {bank['trajectories']:,} training trajectories "
        f"({values:,} stored values, {bank['bytes']:,} bytes) searched at prediction time"
    )
    return ParamSummary(0, 0, 0, note, stored_values=values, stored_bytes=int(bank["bytes"]))


def parameter_summary(model: Any) -> ParamSummary:
    """Parameters of a registry model (see the module docstring)."""
    if isinstance(model, TorchPredictor):
        return _torch_summary(model.module)
    if callable(getattr(model, "bank_summary", None)):
        return _bank_summary(model)
    return ParamSummary(0, 0, 0, "no parameters")
