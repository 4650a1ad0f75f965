"""Fixtures shared across test packages: one ONNX export per torch model for the whole session.

The export is the slow part of both tests/profile/test_onnx.py and tests/bench/
test_models_bench.py (5 to 17 s a model on 2 cores); each exported the same models itself."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pytest


@dataclass(frozen=True)
class Exported:
    """A test model, its ONNX export, a one-thread session on it, and the model's eager outputs
    at 5 agents taken before the export (to show the export leaves the module as it was)."""

    model: object
    info: object
    session: object
    before: list[np.ndarray]


def eager(model, inputs) -> list[np.ndarray]:
    """The module's outputs under inference mode, as numpy arrays."""
    import torch

    with torch.inference_mode():
        return [t.numpy() for t in model.module.eval()(*inputs)]


@pytest.fixture(scope="session")
def onnx_exports(tmp_path_factory):
    """`onnx_exports(name)`: the model `create_for_test(name)` exported once per session."""
    from mpbench.models.base import RandomWeightsWarning
    from mpbench.profile.onnx import export_onnx, ort_session
    from tests.registry_util import create_for_test

    cache: dict[str, Exported] = {}
    folder = tmp_path_factory.mktemp("onnx")

    def get(name: str) -> Exported:
        if name not in cache:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RandomWeightsWarning)
                model = create_for_test(name)
            before = eager(model, model.example_inputs(5))
            info = export_onnx(model, folder / f"{name}.onnx")
            cache[name] = Exported(model, info, ort_session(info.path, threads=1), before)
        return cache[name]

    return get
