"""The torch runtimes: `torch-eager` (the module as `predict` runs it) and `torch-compile`
(`torch.compile(module, dynamic=True)`, inductor, checked against eager).

torch.compile compiles on the first call, and again where a new input shape breaks its guards
(sizes 0 and 1 are specialised, so one agent or one scene is a second graph). Preparing compiles
at `EXPORT_AGENTS` agents (`prepare_s`); `bind` makes the first call of every new input shape
itself, untimed by the suites, and records its seconds in `details["first_call_s"]` (the compile
time a new agent count costs), their sum after preparing in `details["recompile_s"]`. The
kernels read the thread count at run time (`cpp.dynamic_threads`), so one compiled module serves
every `thread_limit`.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable

from mpbench.profile.runtimes.engine import TorchEngine, parity, parity_details, require_parity
from mpbench.profile.runtimes.registry import register_runtime
from mpbench.profile.settings import EXPORT_AGENTS, PARITY_AGENTS, PARITY_TOLERANCE

EAGER, COMPILE = "torch-eager", "torch-compile"
#: Inductor options: thread count read at run time, not baked in at compile time.
COMPILE_OPTIONS = {"cpp.dynamic_threads": True}


def on_device(module, device):
    """`module` in eval mode on `device`: itself on the CPU, a copy elsewhere (so that the
    model's own `predict` keeps its CPU module)."""
    module = module.eval()
    return module if device.type == "cpu" else copy.deepcopy(module).to(device)


@register_runtime(
    EAGER,
    exact=True,
    description="torch eager under inference_mode, as predict runs the module",
    devices=("cpu", "cuda"),
)
def torch_eager(model, workdir, device, threads) -> TorchEngine:
    start = time.perf_counter()
    module = on_device(model.module, device)
    return TorchEngine(EAGER, True, module, device, prepare_s=time.perf_counter() - start)


def _shape_key(inputs: tuple) -> str:
    return " ".join("x".join(map(str, x.shape)) for x in inputs)


class CompiledEngine(TorchEngine):
    """A compiled module whose first call of each input shape (its compile) happens in `bind`,
    timed apart in `details["first_call_s"]` by input shapes."""

    def bind(self, inputs: tuple, threads: int) -> Callable[[], object]:
        call = super().bind(inputs, threads)
        first = self.details.setdefault("first_call_s", {})
        key = _shape_key(inputs)
        if key not in first:
            start = time.perf_counter()
            call()
            first[key] = time.perf_counter() - start
            if "compile_shape" in self.details:
                self.details["recompile_s"] = self.details.get("recompile_s", 0.0) + first[key]
        return call


@register_runtime(
    COMPILE,
    exact=True,
    description="torch.compile(module, dynamic=True), inductor; compile time reported apart",
    devices=("cpu", "cuda"),
)
def torch_compile(model, workdir, device, threads) -> CompiledEngine:
    import torch

    module = on_device(model.module, device)
    compiled = torch.compile(module, dynamic=True, options=COMPILE_OPTIONS)
    engine = CompiledEngine(COMPILE, True, compiled, device)
    engine.details["options"] = dict(COMPILE_OPTIONS)
    inputs = model.example_inputs(EXPORT_AGENTS)
    start = time.perf_counter()
    engine.bind(inputs, threads[0])
    engine.prepare_s = time.perf_counter() - start
    engine.details.update(compile_agents=EXPORT_AGENTS, compile_shape=_shape_key(inputs))
    result = parity(model, engine, PARITY_AGENTS)
    engine.details["parity"] = parity_details(result)
    require_parity(COMPILE, result, PARITY_TOLERANCE)
    return engine
