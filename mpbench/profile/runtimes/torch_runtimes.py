"""The torch runtimes: `torch-eager` (the module as `predict` runs it) and `torch-compile`
(`torch.compile(module, dynamic=True)`, inductor, checked against eager).

torch.compile compiles on the first call, and again where a new input shape breaks its guards
(sizes 0 and 1 are specialised, so one agent or one scene is a second graph). Dynamo guards the
thread count too, so the module is compiled once per thread count it is called at (`Region`,
each with its own recompile limit) and each is called at its own count only. Preparing compiles
at `EXPORT_AGENTS` agents (`prepare_s`); `bind` makes the first call of every new input shape
itself, untimed by the suites, and records its seconds in `details["first_call_s"]` (the compile
time a new agent count costs), their sum after preparing in `details["recompile_s"]`.

Whether compiled code ran is read from dynamo's counters (`runtimes.dynamo`) around every first
call and, through `timed`, around the suites' timed calls: graphs, graph breaks, frames that
fell back to eager (an untraceable call, or the recompile limit), kept in `account()` with the
warnings torch logged (not printed); `fell_back(threads)` says whether a frame of that compiled
module has run in eager, so that a table never quotes it as compiled. Preparing resets dynamo
(`torch._dynamo.reset`): a frame skipped while compiling an earlier model of the same code
would otherwise run in eager here with no counter moving.
"""

from __future__ import annotations

import contextlib
import copy
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from mpbench.core.errors import MpbenchError
from mpbench.profile.runtimes.dynamo import MAX_LOGS, DynamoCounts, Watched, watch
from mpbench.profile.runtimes.engine import TorchEngine, parity, parity_details, require_parity
from mpbench.profile.runtimes.registry import register_runtime
from mpbench.profile.settings import EXPORT_AGENTS, PARITY_AGENTS, PARITY_TOLERANCE

if TYPE_CHECKING:
    from torch import Tensor

EAGER, COMPILE = "torch-eager", "torch-compile"
#: Inductor options: thread count read at run time, not baked in at compile time (so that the
#: compiles of each thread count share inductor's cached kernels).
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


@dataclass
class Region:
    """One compiled object at one thread count, with its own dynamo cache
    (`isolate_recompiles`), so that its recompile limit counts its own shapes only; what its
    calls made dynamo do (`counts`), the first shape one of its frames hit the recompile limit
    at (from then on that frame runs only the graphs it has: a new shape runs in eager), and
    the warnings torch logged."""

    threads: int
    module: object
    counts: DynamoCounts = field(default_factory=DynamoCounts)
    limit_hit_at: str | None = None
    logs: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)  #: every warning whole, for compile.log

    def to_json(self) -> dict:
        return {"counts": self.counts.to_json(), "limit_hit_at": self.limit_hit_at,
                "logs": self.logs}  # fmt: skip


class CompiledEngine(TorchEngine):
    """Compiled modules, one per thread count (`Region`), each compiled and called at its own
    count: dynamo guards the thread count (`GLOBAL_STATE`), so one module timed at 1 and 2
    threads would recompile at every switch until the recompile limit sent it to eager. The
    first call of each input shape (its compile) happens in `bind`, under its thread count,
    timed apart in `details["first_call_s"]`. A frame dynamo gave up on other than by the
    limit (an untraceable call: its code is skipped in every region) is `skipped_at`, kept."""

    def __init__(self, runtime: str, regions: dict[int, Region], device, **kw):
        super().__init__(runtime, True, None, device, **kw)
        self.regions = regions
        self.skipped_at: str | None = None

    def region(self, threads: int) -> Region:
        if threads not in self.regions:
            have = ", ".join(map(str, self.regions))
            raise MpbenchError(f"{self.runtime}: not compiled for {threads} threads (have {have})")
        return self.regions[threads]

    def _note(self, region: Region, seen: Watched, where: str) -> None:
        """Add what dynamo did at `where` to `region`'s account."""
        region.counts = region.counts.plus(seen.counts)
        region.logs = (region.logs + seen.logs)[:MAX_LOGS]
        region.warnings += [f"{where}: {w}" for w in seen.warnings]
        if seen.counts.limit_hits and region.limit_hit_at is None:
            region.limit_hit_at = where
        if seen.counts.failed_frames > seen.counts.limit_hits and self.skipped_at is None:
            self.skipped_at = where

    def bind(self, inputs: tuple, threads: int) -> Callable[[], object]:
        from mpbench.profile.timing import thread_limit, torch_call

        region = self.region(threads)
        call = torch_call(region.module, self.to_device(inputs))
        first = self.details.setdefault("first_call_s", {})
        key = f"{threads} threads: {_shape_key(inputs)}"
        if key not in first:
            with thread_limit(threads), watch() as seen:
                start = time.perf_counter()
                call()
                first[key] = time.perf_counter() - start
            self._note(region, seen, key)
            if "compile_shapes" in self.details:
                self.details["recompile_s"] = self.details.get("recompile_s", 0.0) + first[key]
        return call

    def __call__(self, *inputs: Tensor) -> tuple[Tensor, Tensor]:
        from mpbench.profile.timing import thread_limit

        threads = min(self.regions)
        call = self.bind(inputs, threads)
        with thread_limit(threads):
            traj, logits = call()
        return traj.cpu(), logits.cpu()

    def fell_back(self, threads: int) -> bool:
        """Whether a frame of the module compiled for `threads` has run in eager so far."""
        return self.skipped_at is not None or self.region(threads).limit_hit_at is not None

    @contextlib.contextmanager
    def timed(self, inputs: tuple, threads: int) -> Iterator[dict]:
        region = self.region(threads)
        account: dict = {}
        with watch() as seen:
            yield account
        self._note(region, seen, f"{threads} threads: {_shape_key(inputs)}, timed")
        account.update(fell_back=self.fell_back(threads), recompiles=seen.counts.graphs)

    def warnings(self) -> list[str]:
        """Every warning torch gave while compiling and running, each whole, named by where."""
        return [w for region in self.regions.values() for w in region.warnings]

    def account(self) -> dict:
        """Per thread count, what dynamo did; where a frame first fell back to eager."""
        return {"regions": {str(t): r.to_json() for t, r in self.regions.items()},
                "skipped_at": self.skipped_at}  # fmt: skip


@register_runtime(
    COMPILE,
    exact=True,
    description="torch.compile(module, dynamic=True), inductor, one per thread count; compile "
    "time reported apart",
    devices=("cpu", "cuda"),
)
def torch_compile(model, workdir, device, threads) -> CompiledEngine:
    import torch

    torch._dynamo.reset()  # another model's skipped frames (the same code) would hide this one's
    module = on_device(model.module, device)
    regions = {}
    for t in threads:  # each compiles at its first call, in `bind`, under its thread count
        compiled = torch.compile(
            module, dynamic=True, options=COMPILE_OPTIONS, isolate_recompiles=True
        )
        regions[t] = Region(t, compiled)
    engine = CompiledEngine(COMPILE, regions, device)
    engine.details["options"] = dict(COMPILE_OPTIONS)
    inputs = model.example_inputs(EXPORT_AGENTS)
    start = time.perf_counter()
    for t in threads:
        engine.bind(inputs, t)
    engine.prepare_s = time.perf_counter() - start
    shapes = list(engine.details["first_call_s"])
    engine.details.update(compile_agents=EXPORT_AGENTS, compile_shapes=shapes)
    result = parity(model, engine, PARITY_AGENTS)
    engine.details["parity"] = parity_details(result)
    require_parity(COMPILE, result, PARITY_TOLERANCE)
    return engine
