"""The runtime registry, like the model registry: `@register_runtime` on a factory that prepares
one model's module for a runtime, `list_runtimes("*int8")`, `get_runtime(name)` and
`prepare_runtime(name, model, workdir)` -> an `Engine` (`mpbench.profile.runtimes.engine`).

A runtime is *exact* when it computes the module's fp32 function (parity with torch eager is
checked where it is not eager itself); a non-exact one (int8) changes the predictions, so its
accuracy is scored apart (`MODEL@RUNTIME` rows). A runtime that does not apply to a model (no
torch module; nothing to quantise; a device it does not run on) raises `RuntimeUnavailable`.

A new runtime is a module that calls `@register_runtime`: built in, listed in `BUILTIN_MODULES`;
from an installed package, named in the `mpbench.runtimes` entry-point group
(`mpbench.core.plugins`), registered after the built-in ones.
"""

from __future__ import annotations

import fnmatch
import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from mpbench.core.contract import TorchPredictor
from mpbench.core.errors import MpbenchError
from mpbench.core.plugins import RUNTIMES, load_entry_points
from mpbench.profile.settings import DYNAMIC_SHAPES, ExportShapes

if TYPE_CHECKING:
    import torch

    from mpbench.profile.runtimes.engine import Engine


class RuntimeUnavailable(MpbenchError):
    """A runtime that does not apply to a model or device; the message says why, in one line."""


@dataclass(frozen=True)
class RuntimeSpec:
    """A registered runtime. `factory(model, workdir, device, threads) -> Engine` prepares it."""

    name: str
    exact: bool  #: computes the module's fp32 function (within PARITY_TOLERANCE)
    description: str
    devices: tuple[str, ...]  #: torch device types it runs on ("cpu", "cuda")
    factory: Callable
    #: exports to ONNX: its factory takes `shapes=` (`settings.ExportShapes`, `--onnx-shapes`)
    onnx: bool = False


_RUNTIMES: dict[str, RuntimeSpec] = {}
#: Modules whose import registers the built-in runtimes, in the order tables list them.
BUILTIN_MODULES = (
    "mpbench.profile.runtimes.torch_runtimes",
    "mpbench.profile.runtimes.ort",
    "mpbench.profile.runtimes.torch_int8",
)


_plugins_loaded = False


def _load() -> dict[str, RuntimeSpec]:
    """The registered runtimes: the built-in ones first, then those of installed plug-ins."""
    global _plugins_loaded
    for module in BUILTIN_MODULES:
        importlib.import_module(module)
    if not _plugins_loaded:
        _plugins_loaded = True
        load_entry_points(RUNTIMES)
    return _RUNTIMES


def register_runtime(
    name: str,
    *,
    exact: bool,
    description: str,
    devices: tuple[str, ...] = ("cpu",),
    onnx: bool = False,
) -> Callable[[Callable], Callable]:
    """Register `factory(model, workdir, device, threads) -> Engine` as runtime `name`; with
    `onnx`, the factory takes `shapes=` too (how to export: `settings.ExportShapes`)."""

    def add(fn: Callable) -> Callable:
        if name in _RUNTIMES and _RUNTIMES[name].factory is not fn:
            raise ValueError(f"runtime {name!r} is already registered; pick another name")
        _RUNTIMES[name] = RuntimeSpec(name, exact, description, tuple(devices), fn, onnx)
        return fn

    return add


def list_runtimes(pattern: str = "*") -> list[str]:
    """Registered runtime names matching a wildcard `pattern`, in registration order."""
    return [n for n in _load() if fnmatch.fnmatchcase(n, pattern)]


def get_runtime(name: str) -> RuntimeSpec:
    """The runtime `name`; a one-line MpbenchError listing the known ones if there is none."""
    known = _load()
    if name not in known:
        raise MpbenchError(f"unknown runtime {name!r} (known: {', '.join(known)})")
    return known[name]


def check_runtimes(names) -> tuple[str, ...]:
    """`names` (None: every registered runtime) checked against the registry, in order."""
    if names is None:
        return tuple(_load())
    return tuple(get_runtime(n).name for n in dict.fromkeys(names))


def prepare_runtime(
    name: str,
    model,
    workdir: str | Path,
    device: torch.device | None = None,
    threads: tuple[int, ...] | None = None,
    shapes: ExportShapes | None = None,
) -> Engine:
    """Model `model`'s module prepared on runtime `name` (files, if any, under `workdir`), for
    calls at each of `threads` (default: 1 and every usable core) on `device` (default: CPU);
    an ONNX runtime exports as `shapes` says (default: dynamic axes). RuntimeUnavailable where
    it does not apply."""
    import torch

    from mpbench.core.env import usable_cores

    spec = get_runtime(name)
    device = torch.device("cpu") if device is None else torch.device(device)
    label = getattr(model, "name", type(model).__name__)
    if not isinstance(model, TorchPredictor):
        raise RuntimeUnavailable(f"{name}: model {label} has no torch module (predict only)")
    if device.type not in spec.devices:
        raise RuntimeUnavailable(
            f"{name}: runs on {', '.join(spec.devices)} only, not on {device.type}"
        )
    threads = tuple(sorted(set(threads or (1, usable_cores()))))
    Path(workdir).mkdir(parents=True, exist_ok=True)
    if spec.onnx:
        return spec.factory(model, Path(workdir), device, threads, shapes=shapes or DYNAMIC_SHAPES)
    return spec.factory(model, Path(workdir), device, threads)
