"""ONNX export with a dynamic agent axis, ONNX Runtime sessions, and parity with torch.

`export_onnx` uses the dynamo exporter (`torch.onnx.export(..., dynamo=True)`) only: the legacy
TorchScript exporter silently froze the agent count of the attention models here. The axes that
follow the agent count, or the map's size for a model that reads map polylines, are found from
the contract (`inputs.agent_axes`, `inputs.map_axes`) and exported as
`Dim.DYNAMIC`, which fails loudly where `Dim.AUTO` would silently specialise; the model is traced
at `EXPORT_AGENTS` agents (the exporter specialises sizes 0 and 1), and the written graph is
checked to keep every one of those axes symbolic. `check_parity` then runs the session at other
agent counts, 1 included, against torch eager.
"""

from __future__ import annotations

import logging
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mpbench.core.errors import MpbenchError, first_line
from mpbench.profile.inputs import agent_axes, batched, dynamic_axes, randomised
from mpbench.profile.settings import EXPORT_AGENTS, PARITY_TOLERANCE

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


def export_onnx(
    model, path: str | Path, n_agents_export: int = EXPORT_AGENTS, dynamic_batch: bool = False
) -> ExportInfo:
    """Export `model.module` to `path` with its agent axes dynamic (and axis 0, the batch, if
    `dynamic_batch`), traced on `example_inputs(n_agents_export)`. MpbenchError (one line,
    naming the model) if the export fails or a dynamic axis came out fixed."""
    import torch
    from torch.export import Dim

    name, path = _name(model), Path(path)
    axes = dynamic_axes(model, n_agents_export)
    inputs = model.example_inputs(n_agents_export)
    if dynamic_batch:
        inputs = batched(inputs, _TRACE_BATCH)
        axes = tuple(tuple(sorted({0, *a})) for a in axes)
    dynamic = tuple({a: Dim.DYNAMIC for a in ax} or None for ax in axes)
    path.parent.mkdir(parents=True, exist_ok=True)
    module = model.module.eval()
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
    except Exception as e:
        raise MpbenchError(f"model {name}: ONNX export failed ({first_line(e)})") from None
    finally:
        quiet.setLevel(level)
    seconds = time.perf_counter() - start
    names, shapes, opset = _graph_shapes(path)
    for i, ax in enumerate(axes):
        fixed = [a for a in ax if shapes[i][a].isdigit()]
        if fixed:
            raise MpbenchError(
                f"model {name}: the exporter fixed axis {fixed[0]} of input {names[i]!r} "
                f"at {shapes[i][fixed[0]]} instead of keeping it dynamic"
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
        input_shapes=shapes,
        opset=opset,
        export_s=seconds,
        size_bytes=path.stat().st_size,
        warnings=tuple(seen),
    )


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


def check_parity(
    model, session: OrtSession, n_agents_list: tuple[int, ...] | list[int], seed: int = 0
) -> ParityResult:
    """ONNX Runtime against torch eager (eval, `inference_mode`) on the same inputs, at each
    agent count: the model's example inputs and seeded random ones with padded masks
    (`inputs.randomised`)."""
    import torch

    name = _name(model)
    axes = agent_axes(model)
    module = model.module.eval()
    points = []
    for n in n_agents_list:
        example = model.example_inputs(n)
        diffs = []
        for inputs in (example, randomised(example, axes, seed + n)):
            with torch.inference_mode():
                ref = module(*inputs)
            try:
                out = session(inputs)
                diffs.append([_max_abs(o, r) for o, r in zip(out, ref, strict=True)])
            except MpbenchError as e:
                raise MpbenchError(f"model {name} at {n} agents: {e}") from None
        (traj, traj_scale), (logits, logits_scale) = np.max(diffs, axis=0)
        points.append(ParityPoint(n, *map(float, (traj, logits, traj_scale, logits_scale))))
    return ParityResult(name, tuple(points))
