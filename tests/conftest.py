"""Fixtures shared across test packages: one ONNX export per module for the whole session.

The export is the slow part of every test that prepares an ONNX runtime (2 to 17 s a module on
2 cores), and many tests export the same module with the same weights: tests/profile/test_onnx.py,
tests/bench/test_models_bench.py, the run suites' onnxruntime rows, the runtime tests' toy
modules. `_one_export_per_module` makes the session export each distinct (module, inputs, axes)
once and copy the file for every later request; `onnx_exports(name)` shares the export a runtime
makes (dynamic agents and batch) of each registered model with its ONNX session."""

from __future__ import annotations

import hashlib
import shutil
import warnings
from dataclasses import dataclass
from pathlib import Path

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


def _module_key(module, inputs: tuple, dynamic) -> str:
    """What decides an export's graph: the module's class, structure, every tensor (parameters
    and buffers, persistent or not) and plain attribute of each submodule, the inputs and the
    dynamic axes."""
    import torch

    h = hashlib.blake2b(digest_size=16)
    h.update(f"{type(module).__module__}.{type(module).__qualname__}:{id(type(module))}".encode())
    h.update(repr(module).encode())
    for name, sub in module.named_modules():
        plain = {
            k: v
            for k, v in vars(sub).items()
            if not k.startswith("_") and isinstance(v, int | float | bool | str | tuple | None)
        }
        h.update(f"{name}:{type(sub).__qualname__}:{sorted(plain.items())!r}".encode())
    tensors = [*module.named_parameters(), *module.named_buffers(), *enumerate(inputs)]
    for name, x in tensors:
        x = x.detach().cpu() if isinstance(x, torch.Tensor) else torch.as_tensor(x)
        h.update(f"{name}:{x.dtype}:{tuple(x.shape)}".encode())
        h.update(x.contiguous().numpy().tobytes())
    h.update(repr(dynamic).encode())
    return h.hexdigest()


def _copy_export(src: Path, dst: Path) -> None:
    """The export at `src` (its graph, and its weights file `src.name + ".data"` if it has
    one) as `dst`, the graph's pointers to that file renamed (`dst.name + ".data"`)."""
    import onnx

    graph = onnx.load(str(src), load_external_data=False)
    data = src.with_name(src.name + ".data")
    if data.exists():
        shutil.copyfile(data, dst.with_name(dst.name + ".data"))
        for tensor in onnx.external_data_helper._get_all_tensors(graph):
            for entry in tensor.external_data:
                if entry.key == "location":
                    entry.value = dst.name + ".data"
    onnx.save(graph, str(dst))


@pytest.fixture(scope="session", autouse=True)
def _one_export_per_module(tmp_path_factory):
    """Each distinct export once per session (the graph is a function of the key): a later
    request gets a copy of the files and the first export's seconds and warnings. Not memoised:
    a test that replaced `torch.onnx.export` (to make it fail), and an export that wrote files
    other than its graph and weights."""
    import torch

    from mpbench.profile import onnx

    real, original = onnx._export_quietly, torch.onnx.export
    store = tmp_path_factory.mktemp("onnx-memo")
    done: dict[str, tuple[Path, tuple]] = {}

    def memo(module, inputs, path, dynamic):
        if torch.onnx.export is not original:
            return real(module, inputs, path, dynamic)
        key, path = _module_key(module, inputs, dynamic), Path(path)
        if key in done:
            _copy_export(done[key][0], path)
            return done[key][1]
        before = set(path.parent.iterdir())
        result = real(module, inputs, path, dynamic)
        if set(path.parent.iterdir()) - before <= {path, path.with_name(path.name + ".data")}:
            _copy_export(path, store / f"{key}.onnx")
            done[key] = (store / f"{key}.onnx", result)
        return result

    onnx._export_quietly = memo
    yield
    onnx._export_quietly = real


@pytest.fixture(scope="session")
def onnx_exports(tmp_path_factory):
    """`onnx_exports(name)`: the model `create_for_test(name)` exported once per session, as the
    onnxruntime runtime exports it (dynamic agents and batch)."""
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
            info = export_onnx(model, folder / f"{name}.onnx", dynamic_batch=True)
            cache[name] = Exported(model, info, ort_session(info.path, threads=1), before)
        return cache[name]

    return get
