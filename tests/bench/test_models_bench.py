"""pytest-benchmark: one scene of N agents through every registered model, per runtime.

Torch models: the module under `torch.inference_mode` (1 thread) and its ONNX Runtime export (1
thread); the numpy / scikit-learn baselines: `predict` on a synthetic scene of N agents. Each
benchmark carries the model's parameters and, for torch models, its MACs and FLOPs at N in
`extra_info`, so the JSON (`.benchmarks/pytest-benchmark.json`, written by every test run, CI
included) says what was timed. Nothing here asserts on time: the outputs' shapes and values are
checked, the counts are checked by tests/profile.
"""

from __future__ import annotations

import numpy as np
import pytest

from mpbench.core.contract import TorchPredictor
from mpbench.models.registry import create_model
from tests.registry_util import create_for_test, shipped_models

AGENTS = (1, 32, 256)
TRAIN = "synthetic:scenes=120,seed=11"  #: a small bank for the nearest-neighbour baselines


@pytest.fixture(scope="module")
def maps():
    from mpbench.maps.provider import open_maps

    return open_maps("auto")


@pytest.fixture(scope="module")
def models(maps, onnx_exports):
    """name -> (model, ONNX session or None), created, fitted and exported once (torch models:
    the session's one export, tests/conftest.py, which tests/profile/test_onnx.py reuses)."""
    from mpbench.data.sources import load_source

    cache: dict = {}

    def get(name: str):
        if name not in cache:
            model = create_for_test(name)
            if isinstance(model, TorchPredictor):
                e = onnx_exports(name)
                cache[name] = (e.model, e.session)
                return cache[name]
            if hasattr(model, "fit"):
                model.fit(load_source(TRAIN, "train").scenes, maps)
            cache[name] = (model, None)
        return cache[name]

    return get


_MACS: dict[tuple[str, int], int] = {}


def _macs(model, n: int) -> int:
    """fvcore's MACs of `model` at `n` agents, counted once for both of its runtimes."""
    from mpbench.profile.counting import count_macs

    key = (model.name, n)
    if key not in _MACS:
        _MACS[key] = count_macs(model, n, "fvcore").macs
    return _MACS[key]


def _torch_call(model, runtime: str, session, n: int):
    from mpbench.profile.timing import torch_call

    inputs = model.example_inputs(n)
    return session.bind(inputs) if runtime == "onnxruntime" else torch_call(model.module, inputs)


def _cases() -> list[tuple[str, str]]:
    """(model, runtime) for every registered model: torch models on eager and ONNX Runtime, the
    others through `predict`."""
    out = []
    for name in shipped_models():
        torch_model = isinstance(create_model(name), TorchPredictor)
        out += [
            (name, r) for r in (("torch-eager", "onnxruntime") if torch_model else ("predict",))
        ]
    return out


@pytest.mark.parametrize("n", AGENTS)
@pytest.mark.parametrize(("name", "runtime"), _cases())
def test_model_latency(benchmark, models, maps, name, runtime, n):
    from mpbench.profile.inputs import scenes_of
    from mpbench.profile.params import parameter_summary

    model, session = models(name)
    torch_model = runtime != "predict"
    info = {"model": name, "n_agents": n, "params": parameter_summary(model).total}
    if torch_model:
        macs = _macs(model, n)
        info.update(runtime=runtime, macs=macs, flops=2 * macs, threads=1)
        from mpbench.profile.timing import thread_limit

        with thread_limit(1):
            out = benchmark(_torch_call(model, runtime, session, n))
        traj = np.asarray(out[0])
        assert traj.shape == (1, model.modes, model.task.horizon, 2) and np.isfinite(traj).all()
    else:
        info.update(runtime=runtime)
        scene = scenes_of(n, 1, seed=3)[0]
        pred = benchmark(model.predict, [scene], maps)
        assert pred.trajectories.shape == (1, model.modes, model.task.horizon, 2)
        assert np.isfinite(pred.trajectories).all()
    benchmark.extra_info.update(info)
