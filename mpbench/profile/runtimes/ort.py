"""The ONNX Runtime runtimes: `onnxruntime` (the module exported with a dynamic agent axis,
`mpbench.profile.onnx`, refused unless it matches torch at `PARITY_AGENTS`) and
`onnxruntime-int8` (that fp32 export through `onnxruntime.quantization.quantize_dynamic`, QInt8
weights, after ONNX Runtime's `quant_pre_process`; unavailable where no node quantises; its
difference from torch eager is recorded as information, not a gate: it is not exact).

With `shapes.kind == "static"` (`--onnx-shapes static`) each exports one graph per input shape
instead (`runtimes.ort_static`): the agent counts of `shapes.agents` when prepared, each checked
against torch at its own count; `details["onnx_shapes"]` says which was used.
"""

from __future__ import annotations

import contextlib
import logging
import time
from pathlib import Path

from mpbench.core.errors import MpbenchError, first_line
from mpbench.profile.runtimes.engine import OrtEngine, parity, parity_details, require_parity
from mpbench.profile.runtimes.ort_static import GraphMaker, static_engine
from mpbench.profile.runtimes.registry import RuntimeUnavailable, register_runtime
from mpbench.profile.settings import (
    DYNAMIC,
    DYNAMIC_SHAPES,
    PARITY_AGENTS,
    PARITY_TOLERANCE,
    STATIC,
)

ORT, ORT_INT8 = "onnxruntime", "onnxruntime-int8"
#: Words in the op types `quantize_dynamic` writes (MatMulInteger, DynamicQuantizeLinear, ...).
QUANTISED_OPS = ("Integer", "Quant")


def _export(model, workdir: Path, stem: str, inputs: tuple | None = None) -> dict:
    """The fp32 export of `model` as details: dynamic agents and batch, or, given `inputs`,
    static at their shapes."""
    from dataclasses import asdict

    from mpbench.profile.onnx import export_onnx

    name = getattr(model, "name", type(model).__name__)
    path = workdir / f"{name}{stem}.onnx"
    if inputs is not None:
        return asdict(export_onnx(model, path, shapes=STATIC, inputs=inputs))
    return asdict(export_onnx(model, path, dynamic_batch=True))


def _static_fp32(model, workdir: Path) -> GraphMaker:
    """Makes a static fp32 graph of given inputs' shapes."""

    def make(inputs: tuple, stem: str) -> tuple[Path, dict]:
        export = _export(model, workdir, stem, inputs)
        return Path(export["path"]), {"export": export}

    return make


@register_runtime(
    ORT, exact=True, description="ONNX Runtime (fp32) on the dynamo export", onnx=True
)
def onnxruntime(model, workdir, device, threads, shapes=DYNAMIC_SHAPES) -> OrtEngine:
    if shapes.kind == STATIC:
        make = _static_fp32(model, workdir)
        return static_engine(ORT, True, model, make, threads, shapes.agents)
    from mpbench.profile.onnx import sessions_of

    start = time.perf_counter()
    export = _export(model, workdir, "")
    sessions, memory = sessions_of(Path(export["path"]), threads)
    engine = OrtEngine(ORT, True, sessions, memory, prepare_s=time.perf_counter() - start)
    result = parity(model, engine, PARITY_AGENTS)
    engine.details.update(onnx_shapes=DYNAMIC, export=export, parity=parity_details(result))
    require_parity(ORT, result, PARITY_TOLERANCE)
    return engine


class _Quiet(logging.Filter):
    """Drops the quantizer's advice to pre-process (given when pre-processing failed)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "pre-process" not in record.getMessage()


def quantise(src: Path, dst: Path) -> dict:
    """`quantize_dynamic(src -> dst)` with QInt8 weights, pre-processed where ONNX Runtime's
    `quant_pre_process` takes the graph: what was done, as details."""
    from onnxruntime.quantization import QuantType, quantize_dynamic
    from onnxruntime.quantization.shape_inference import quant_pre_process

    pre = src.with_name(src.stem + "-pre.onnx")
    try:
        # Where symbolic shape inference stops short it saves the graph to the current folder
        # (`sym_shape_infer_temp.onnx` and a `<uuid>.data`; no option moves them): run it
        # from the runtime's own work folder, so that they land there.
        with contextlib.chdir(src.parent):  # `pre` is beside `src`
            quant_pre_process(src.name, pre.name)
        done = {"pre_process": True}
    except Exception as e:
        pre, done = src, {"pre_process": False, "pre_process_error": first_line(e)}
    root, quiet = logging.getLogger(), _Quiet()
    root.addFilter(quiet)
    try:
        quantize_dynamic(str(pre), str(dst), weight_type=QuantType.QInt8)
    except Exception as e:
        raise MpbenchError(f"{src.name}: quantize_dynamic failed ({first_line(e)})") from None
    finally:
        root.removeFilter(quiet)
    return {
        **done,
        "weight_type": "QInt8",
        "quantised_nodes": _quantised_nodes(dst),
        "path": str(dst),
        "size_bytes": dst.stat().st_size,
    }


def _quantised_nodes(path: Path) -> int:
    """Nodes of the graph at `path` that are quantised ops."""
    import onnx

    graph = onnx.load(str(path), load_external_data=False).graph
    return sum(any(w in n.op_type for w in QUANTISED_OPS) for n in graph.node)


def _int8(model, workdir: Path, stem: str, inputs: tuple | None = None) -> tuple[dict, dict]:
    """(the fp32 export, its quantisation) as details; RuntimeUnavailable where no node of the
    graph quantises."""
    export = _export(model, workdir, f"{stem}-fp32", inputs)
    src = Path(export["path"])
    quant = quantise(src, src.with_name(src.stem.removesuffix("-fp32") + "-int8.onnx"))
    if not quant["quantised_nodes"]:
        name = getattr(model, "name", type(model).__name__)
        raise RuntimeUnavailable(f"{ORT_INT8}: nothing in model {name}'s graph quantises")
    return export, quant


def _static_int8(model, workdir: Path) -> GraphMaker:
    """Makes a static int8 graph of given inputs' shapes."""

    def make(inputs: tuple, stem: str) -> tuple[Path, dict]:
        export, quant = _int8(model, workdir, stem, inputs)
        return Path(quant["path"]), {"export": export, "quantisation": quant}

    return make


@register_runtime(
    ORT_INT8,
    exact=False,
    description="ONNX Runtime on the export's dynamic int8 quantisation (QInt8 weights)",
    onnx=True,
)
def onnxruntime_int8(model, workdir, device, threads, shapes=DYNAMIC_SHAPES) -> OrtEngine:
    if shapes.kind == STATIC:
        make = _static_int8(model, workdir)
        return static_engine(ORT_INT8, False, model, make, threads, shapes.agents)
    from mpbench.profile.onnx import sessions_of

    start = time.perf_counter()
    export, quant = _int8(model, workdir, "")
    sessions, memory = sessions_of(Path(quant["path"]), threads)
    engine = OrtEngine(ORT_INT8, False, sessions, memory, prepare_s=time.perf_counter() - start)
    result = parity(model, engine, PARITY_AGENTS)
    engine.details.update(onnx_shapes=DYNAMIC, export=export, quantisation=quant)
    engine.details["vs_eager"] = parity_details(result)
    return engine
