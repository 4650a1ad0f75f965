"""What a prepared runtime gives the suites: an `Engine`.

- `bind(inputs, threads)`: a zero-argument call of the module on `inputs` (converted or moved
  once, here), what the latency suites time at `threads` threads (torch engines run under the
  caller's `thread_limit`; ONNX Runtime has a session per thread count);
- `engine(*inputs)`: `(traj, logits)` as CPU torch tensors, what accuracy rows predict through;
- `memory(inputs)`: a stand-in call measured for peak memory instead of the timed one, or None;
- `prepare_s`: seconds spent preparing (export, compile, quantise), reported apart from latency;
- `details`: a JSON-able account of the preparation (export, parity, warnings, compile times);
- `timed(inputs, threads)` and `account()`: what the runtime did during the timed calls and
  over all calls (torch-compile: dynamo's graphs, graph breaks and fallbacks to eager);
- `warnings()`: the warnings it kept from printing, for the run's `compile.log`.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import asdict
from typing import TYPE_CHECKING

import numpy as np

from mpbench.core.errors import MpbenchError

if TYPE_CHECKING:
    import torch
    from torch import Tensor

    from mpbench.profile.onnx import OrtSession, ParityResult


class Engine:
    """A model's module on one runtime (module docstring)."""

    def __init__(self, runtime: str, exact: bool, prepare_s: float = 0.0, details=None):
        self.runtime, self.exact = runtime, exact
        self.prepare_s = float(prepare_s)
        self.details: dict = dict(details or {})

    def bind(self, inputs: tuple, threads: int) -> Callable[[], object]:
        raise NotImplementedError

    def __call__(self, *inputs: Tensor) -> tuple[Tensor, Tensor]:
        raise NotImplementedError

    def memory(self, inputs: tuple) -> Callable[[], object] | None:
        """A stand-in for `bind(inputs, 1)` measured for peak memory instead; None: the timed
        call itself."""
        return None

    def timed(self, inputs: tuple, threads: int) -> contextlib.AbstractContextManager[dict]:
        """Around the timed calls of `bind(inputs, threads)`: yields a dict that, on leaving,
        holds what the runtime did meanwhile (a compiler: `fell_back`, `recompiles`); {} for
        a runtime with nothing to say."""
        return contextlib.nullcontext({})

    def account(self) -> dict:
        """What the runtime did over all its calls so far, as details ({}: nothing to say)."""
        return {}

    def warnings(self) -> list[str]:
        """The warnings it kept from printing (torch.compile's), each whole, for the run's
        `compile.log`."""
        return []


class TorchEngine(Engine):
    """A torch module (eager, compiled or quantised) on `device`: inputs are moved there once
    in `bind`, and calls run in eval mode under `torch.inference_mode()`."""

    def __init__(self, runtime: str, exact: bool, module, device: torch.device, **kw):
        super().__init__(runtime, exact, **kw)
        self.module, self.device = module, device

    def to_device(self, inputs: tuple) -> tuple:
        return tuple(x.to(self.device) for x in inputs)

    def bind(self, inputs: tuple, threads: int) -> Callable[[], object]:
        from mpbench.profile.timing import torch_call

        return torch_call(self.module, self.to_device(inputs))

    def __call__(self, *inputs: Tensor) -> tuple[Tensor, Tensor]:
        traj, logits = self.bind(inputs, 1)()
        return traj.cpu(), logits.cpu()


class OrtEngine(Engine):
    """ONNX Runtime sessions of one graph, one per thread count, and a session without the
    memory arena (the arena keeps its warm-up peak) for measuring a call's memory."""

    def __init__(self, runtime: str, exact: bool, sessions: dict, memory_session, **kw):
        super().__init__(runtime, exact, **kw)
        self.sessions: dict[int, OrtSession] = sessions
        self.memory_session = memory_session

    def session(self, threads: int) -> OrtSession:
        if threads not in self.sessions:
            have = ", ".join(map(str, self.sessions))
            raise MpbenchError(f"{self.runtime}: no session of {threads} threads (have {have})")
        return self.sessions[threads]

    def bind(self, inputs: tuple, threads: int) -> Callable[[], object]:
        return self.session(threads).bind(inputs)

    def __call__(self, *inputs: Tensor) -> tuple[Tensor, Tensor]:
        import torch

        traj, logits = self.session(max(self.sessions))(inputs)
        return torch.from_numpy(traj), torch.from_numpy(logits)

    def memory(self, inputs: tuple) -> Callable[[], object] | None:
        return self.memory_session.bind(inputs)


def parity(model, engine: Engine, n_agents: tuple[int, ...]) -> ParityResult:
    """`engine` against torch eager at each agent count (`mpbench.profile.onnx.check_parity`:
    the example inputs and seeded random ones with padding)."""
    from mpbench.profile.onnx import check_parity

    def run(inputs: tuple) -> list[np.ndarray]:
        return [t.detach().numpy() for t in engine(*inputs)]

    return check_parity(model, run, n_agents)


def parity_details(result: ParityResult) -> dict:
    """A parity result as details: every point, and the largest differences."""
    return {**asdict(result), "max_abs": result.max_abs}


def require_parity(runtime: str, result: ParityResult, tolerance: float) -> None:
    """MpbenchError unless `result` is within `tolerance` (an exact runtime that is not)."""
    if not result.ok(tolerance):
        raise MpbenchError(
            f"{runtime} differs from torch eager by {result.max_scaled:.2e} of its outputs' "
            f"scale (tolerance {tolerance:g})"
        )
