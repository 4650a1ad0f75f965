"""ONNX export with a dynamic agent axis, ONNX Runtime sessions, and parity with torch.

`export_onnx` uses the dynamo exporter (`torch.onnx.export(..., dynamo=True)`) only: the legacy
TorchScript exporter silently froze the agent count of the attention models here. The axes that
follow the agent count, or the map's size for a model that reads map polylines, are found from
the contract (`inputs.agent_axes`, `inputs.map_axes`) and exported as
`Dim.DYNAMIC`, which fails loudly where `Dim.AUTO` would silently specialise; the model is traced
at `EXPORT_AGENTS` agents (the exporter specialises sizes 0 and 1), and the written graph is
checked to keep every one of those axes symbolic. `check_parity` then runs the session at other
agent counts, 1 included, against torch eager.

With `shapes="static"` (`--onnx-shapes static`) every axis is fixed at the inputs traced, so one
graph serves one input shape: for modules whose export with dynamic axes fails (a per-scene
Python loop over the batch, a shape read as a Python int, data-dependent sizes);
`runtimes.ort_static` keeps a graph per shape. A failed export is one line naming what to change
(`export_failure`): the construct torch's message points at, and the static option.
"""

from __future__ import annotations

import logging
import re
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mpbench.core.errors import MpbenchError, first_line
from mpbench.profile.inputs import agent_axes, batched, dynamic_axes, randomised
from mpbench.profile.settings import DYNAMIC, EXPORT_AGENTS, ONNX_SHAPES, PARITY_TOLERANCE, STATIC

if TYPE_CHECKING:
    from torch import Tensor

#: Batch size a dynamic-batch export is traced at (the exporter specialises a size of 1).
_TRACE_BATCH = 2


@dataclass(frozen=True)
class OrtSettings:
    """ONNX Runtime session options: one model, one call at a time, on the CPU unless `device`
    is a CUDA device (`ort_providers`)."""

    threads: int = 1  #: intra-op threads
    allow_spinning: bool = False  #: idle pool threads spin (ORT's default) or sleep; off, so
    #: that ONNX Runtime does not steal cores from a system timed right after it (interleaving)
    cpu_mem_arena: bool = True  #: ORT's default; its arena keeps the warm-up's peak, so a
    #: session for measuring a call's memory (`time_interleaved(memory_systems=...)`) turns it off
    log_severity: int = 3  #: 3 = errors only
    device: str = "cpu"  #: "cpu", or "cuda[:N]": CUDAExecutionProvider first, the CPU's after


def ort_providers(device: str = "cpu") -> list:
    """The execution providers of a session on `device`; MpbenchError (one line) for CUDA
    where this onnxruntime has no CUDAExecutionProvider."""
    import onnxruntime as ort

    kind, _, index = str(device).partition(":")
    if kind != "cuda":
        return ["CPUExecutionProvider"]
    if "CUDAExecutionProvider" not in ort.get_available_providers():
        raise MpbenchError(
            f"onnxruntime {ort.__version__} has no CUDAExecutionProvider (providers: "
            f"{', '.join(ort.get_available_providers())}); install onnxruntime-gpu"
        )
    return [("CUDAExecutionProvider", {"device_id": int(index or 0)}), "CPUExecutionProvider"]


@dataclass(frozen=True)
class ExportInfo:
    """What `export_onnx` wrote. `input_shapes` are the ONNX graph's input dims, symbolic ones
    by name (e.g. ("1", "s4", "20", "6")); `warnings` the distinct exporter warnings."""

    model: str
    path: str  #: the ONNX file (a string, so that `asdict` is JSON-able)
    n_agents_export: int
    input_names: tuple[str, ...]
    dynamic_axes: tuple[tuple[int, ...], ...]  #: per input, the axes left dynamic
    input_shapes: tuple[tuple[str, ...], ...]
    opset: int
    export_s: float  #: wall time of the export, seconds
    size_bytes: int
    warnings: tuple[str, ...]
    shapes: str = DYNAMIC  #: "dynamic" (the axes above symbolic) or "static" (every axis fixed)


def _name(model) -> str:
    return getattr(model, "name", type(model).__name__)


def _graph_shapes(path: Path) -> tuple[tuple[str, ...], tuple[tuple[str, ...], ...], int]:
    """(input names, input dims as strings, default-domain opset) of an ONNX file."""
    import onnx

    graph = onnx.load(str(path), load_external_data=False)
    names = tuple(i.name for i in graph.graph.input)
    shapes = tuple(
        tuple(d.dim_param or str(d.dim_value) for d in i.type.tensor_type.shape.dim)
        for i in graph.graph.input
    )
    opset = next((o.version for o in graph.opset_import if o.domain in ("", "ai.onnx")), 0)
    return names, shapes, opset


#: What to change, by a phrase of torch's export error (lower case) -> the construct it means.
EXPORT_CAUSES = (
    (
        "fake tensor in the exported program constant",
        "a fake tensor in the exported program's constants: a tensor made in forward from "
        "Python data (torch.tensor(...)/a per-scene loop)",
    ),
    (
        "data-dependent",
        "control flow or a size from a tensor's values (if/int()/float()/.item() of a tensor "
        "in forward)",
    ),
)
#: torch's account of a dynamic axis that tracing fixed: its size, input and axis.
_FIXED = re.compile(
    r"inferred a static shape of (\d+) for dimension inputs\['(\w+)'\]\.shape\[(\d+)\]"
)
STATIC_HINT = "or use --onnx-shapes static"


def export_failure(e: BaseException, dynamic_batch: bool) -> str:
    """What to change, in words, for an export that failed with `e`: the construct torch's
    message shows (a fake tensor in the constants, data-dependent control flow, an axis that
    tracing fixed: mpbench's dynamic batch axis or an agent axis), else torch's first line."""
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(e))
    low = text.lower()
    for phrase, construct in EXPORT_CAUSES:
        if phrase in low:
            return construct
    fixed = _FIXED.search(text)
    if fixed is None:
        return first_line(e)
    size, name, axis = fixed.group(1), fixed.group(2), int(fixed.group(3))
    if axis == 0 and dynamic_batch:
        return (
            f"axis 0 of input {name!r}, mpbench's dynamic batch axis (scenes per call), came out "
            f"fixed at {size} in tracing: a per-scene Python loop (for b in range(x.shape[0])) "
            "or a batch size read as a Python int"
        )
    return (
        f"tracing fixed axis {axis} of input {name!r} at {size}, an axis that follows the "
        "agent count: a loop over agents or a shape read as a Python int in forward"
    )


def _export_quietly(module, inputs: tuple, path: Path, dynamic) -> tuple[float, list]:
    """`torch.onnx.export` (dynamo) of `module` on `inputs`: (seconds, warnings caught)."""
    import torch

    quiet = logging.getLogger("torch.onnx")
    level = quiet.level
    start = time.perf_counter()
    try:
        quiet.setLevel(logging.ERROR)  # "torchvision is not installed", once per op
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            torch.onnx.export(
                module, inputs, str(path), dynamo=True, dynamic_shapes=dynamic, verbose=False
            )
    finally:
        quiet.setLevel(level)
    return time.perf_counter() - start, caught


def export_onnx(
    model,
    path: str | Path,
    n_agents_export: int = EXPORT_AGENTS,
    dynamic_batch: bool = False,
    shapes: str = DYNAMIC,
    inputs: tuple | None = None,
) -> ExportInfo:
    """Export `model.module` to `path`, traced on `inputs` (default `example_inputs(
    n_agents_export)`): with its agent axes dynamic (and axis 0, the batch, if `dynamic_batch`),
    or with `shapes="static"` every axis fixed at `inputs`' sizes. MpbenchError (one line,
    naming the model and what to change) if the export fails or a dynamic axis came out fixed."""
    from torch.export import Dim

    if shapes not in ONNX_SHAPES:
        raise MpbenchError(f"ONNX shapes {shapes!r}: choose one of {', '.join(ONNX_SHAPES)}")
    name, path = _name(model), Path(path)
    inputs = model.example_inputs(n_agents_export) if inputs is None else inputs
    if shapes == STATIC:
        axes: tuple = tuple(() for _ in inputs)
        n_agents_export = _agents_in(model, inputs)
    else:
        axes = dynamic_axes(model, n_agents_export)
        if dynamic_batch:
            inputs = batched(inputs, _TRACE_BATCH)
            axes = tuple(tuple(sorted({0, *a})) for a in axes)
    dynamic = (
        None if shapes == STATIC else tuple({a: Dim.DYNAMIC for a in ax} or None for ax in axes)
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        seconds, caught = _export_quietly(model.module.eval(), inputs, path, dynamic)
    except Exception as e:
        what = (
            "static shapes"
            if shapes == STATIC
            else "dynamic agent" + (" and batch axes" if dynamic_batch else " axes")
        )
        hint = "" if shapes == STATIC else f"; change that in the module's forward, {STATIC_HINT}"
        raise MpbenchError(
            f"model {name}: ONNX export ({what}) failed: {export_failure(e, dynamic_batch)}{hint}"
        ) from None
    names, dims, opset = _graph_shapes(path)
    for i, ax in enumerate(axes):
        fixed = [a for a in ax if dims[i][a].isdigit()]
        if fixed:
            raise MpbenchError(
                f"model {name}: the exporter fixed axis {fixed[0]} of input {names[i]!r} "
                f"at {dims[i][fixed[0]]} instead of keeping it dynamic; {STATIC_HINT}"
            )
    seen = dict.fromkeys(
        f"{w.category.__name__}: {str(w.message).splitlines()[0][:200]}" for w in caught
    )
    return ExportInfo(
        model=name,
        path=str(path),
        n_agents_export=n_agents_export,
        input_names=names,
        dynamic_axes=axes,
        input_shapes=dims,
        opset=opset,
        export_s=seconds,
        size_bytes=path.stat().st_size,
        warnings=tuple(seen),
        shapes=shapes,
    )


def _agents_in(model, inputs: tuple) -> int:
    """The agent count of `inputs`: the size of the first axis that follows it."""
    axes = agent_axes(model)
    i, ax = next((i, ax) for i, ax in enumerate(axes) if ax)
    return int(inputs[i].shape[ax[0]])


class OrtSession:
    """An ONNX Runtime session (CPU unless `settings.device`): `intra_op_num_threads = threads`,
    one inter-op thread, sequential execution, every graph optimisation. `session(inputs)` runs
    it on a tuple of tensors or arrays in the module's order (`example_inputs(n)`; bool stays
    bool) -> its outputs as numpy arrays; `bind(inputs)` gives a zero-argument call with the
    inputs converted once, for timing."""

    def __init__(self, path: str | Path, settings: OrtSettings = OrtSettings()):
        import onnxruntime as ort

        opts = ort.SessionOptions()
        opts.intra_op_num_threads = settings.threads
        opts.inter_op_num_threads = 1
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        opts.log_severity_level = settings.log_severity
        opts.enable_cpu_mem_arena = settings.cpu_mem_arena
        spin = "1" if settings.allow_spinning else "0"
        opts.add_session_config_entry("session.intra_op.allow_spinning", spin)
        self.path, self.settings = Path(path), settings
        providers = ort_providers(settings.device)
        try:
            self.session = ort.InferenceSession(str(path), opts, providers=providers)
        except Exception as e:
            raise MpbenchError(f"{path}: ONNX Runtime cannot load it ({first_line(e)})") from None
        self.input_names = tuple(i.name for i in self.session.get_inputs())

    def feeds(self, inputs: tuple) -> dict[str, np.ndarray]:
        """Inputs (tensors or arrays, in the module's order) -> the session's feed dict."""
        if len(inputs) != len(self.input_names):
            raise MpbenchError(
                f"{self.path.name}: {len(inputs)} inputs given, the graph takes "
                f"{len(self.input_names)} ({', '.join(self.input_names)})"
            )
        arrays = (
            x.detach().cpu().numpy() if hasattr(x, "detach") else np.asarray(x) for x in inputs
        )
        return {n: np.ascontiguousarray(a) for n, a in zip(self.input_names, arrays, strict=True)}

    def run(self, feeds: dict[str, np.ndarray]) -> list[np.ndarray]:
        try:
            return self.session.run(None, feeds)
        except Exception as e:
            shapes = ", ".join(f"{k} {tuple(v.shape)}" for k, v in feeds.items())
            raise MpbenchError(
                f"{self.path.name}: run failed on {shapes} ({first_line(e)})"
            ) from None

    def __call__(self, inputs: tuple) -> list[np.ndarray]:
        return self.run(self.feeds(inputs))

    def bind(self, inputs: tuple) -> Callable[[], list[np.ndarray]]:
        feeds = self.feeds(inputs)
        return lambda: self.session.run(None, feeds)


def ort_session(path: str | Path, threads: int = 1, **options) -> OrtSession:
    """`OrtSession(path, OrtSettings(threads=threads, **options))`."""
    return OrtSession(path, OrtSettings(threads=threads, **options))


def sessions_of(path: str | Path, threads: tuple[int, ...]) -> tuple[dict, OrtSession]:
    """Sessions of `path` per thread count, and one without the memory arena for memory."""
    sessions = {t: ort_session(path, t) for t in threads}
    return sessions, ort_session(path, 1, cpu_mem_arena=False)


@dataclass(frozen=True)
class ParityPoint:
    """Largest |ONNX Runtime - torch eager| at one agent count, over its example inputs and its
    seeded random inputs: trajectories in metres, logits unitless; and the largest |torch eager|
    output of each (at least 1), the scale float32's rounding grows with."""

    n_agents: int
    traj_max_abs_m: float
    logits_max_abs: float
    traj_scale_m: float = 1.0
    logits_scale: float = 1.0


@dataclass(frozen=True)
class ParityResult:
    """ONNX Runtime against torch eager for one model, per agent count checked."""

    model: str
    points: tuple[ParityPoint, ...]

    @property
    def traj_max_abs_m(self) -> float:
        return max(p.traj_max_abs_m for p in self.points)

    @property
    def max_abs(self) -> dict[str, float]:
        """The largest differences over every agent count, by output."""
        return {"trajectories_m": self.traj_max_abs_m, "logits": self.logits_max_abs}

    @property
    def logits_max_abs(self) -> float:
        return max(p.logits_max_abs for p in self.points)

    @property
    def max_scaled(self) -> float:
        """The largest difference relative to its output's scale, over outputs and counts."""
        return max(
            max(p.traj_max_abs_m / p.traj_scale_m, p.logits_max_abs / p.logits_scale)
            for p in self.points
        )

    def ok(self, tolerance: float = PARITY_TOLERANCE) -> bool:
        """Every difference below `tolerance` times its output's scale (absolute for outputs
        under 1: metres for trajectories), at every agent count: random inputs can drive a
        model's trajectories to kilometres, where float32 steps are 1e-4 m apart."""
        return self.max_scaled < tolerance


def _max_abs(a: np.ndarray, b: Tensor) -> tuple[float, float]:
    """(largest |a - b|, the scale: largest |b|, at least 1)."""
    ref = b.detach().numpy().astype(np.float64)
    if a.shape != ref.shape:
        raise MpbenchError(f"ONNX output shape {a.shape} differs from torch's {ref.shape}")
    diff = float(np.max(np.abs(a.astype(np.float64) - ref), initial=0.0))
    return diff, float(max(1.0, np.max(np.abs(ref), initial=0.0)))


def parity_point(
    model, session: Callable, inputs: tuple, seed: int, n_agents: int | None = None
) -> ParityPoint:
    """ONNX Runtime (`session(inputs)` -> numpy outputs) against torch eager (eval,
    `inference_mode`) on `inputs` and on seeded random ones of the same shapes with padded
    masks (`inputs.randomised`), at `n_agents` (default: the agent count of `inputs`)."""
    import torch

    name = _name(model)
    n = _agents_in(model, inputs) if n_agents is None else n_agents
    module = model.module.eval()
    diffs = []
    for given in (inputs, randomised(inputs, agent_axes(model), seed)):
        with torch.inference_mode():
            ref = module(*given)
        try:
            out = session(given)
            diffs.append([_max_abs(o, r) for o, r in zip(out, ref, strict=True)])
        except MpbenchError as e:
            raise MpbenchError(f"model {name} at {n} agents: {e}") from None
    (traj, traj_scale), (logits, logits_scale) = np.max(diffs, axis=0)
    return ParityPoint(n, *map(float, (traj, logits, traj_scale, logits_scale)))


def check_parity(
    model, session: OrtSession, n_agents_list: tuple[int, ...] | list[int], seed: int = 0
) -> ParityResult:
    """ONNX Runtime against torch eager on the same inputs, at each agent count: the model's
    example inputs and seeded random ones with padded masks (`parity_point`)."""
    points = [
        parity_point(model, session, model.example_inputs(n), seed + n, n) for n in n_agents_list
    ]
    return ParityResult(_name(model), tuple(points))
