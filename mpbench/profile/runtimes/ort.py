"""The ONNX Runtime runtimes: `onnxruntime` (the module exported with a dynamic agent axis,
`mpbench.profile.onnx`, refused unless it matches torch at `PARITY_AGENTS`) and
`onnxruntime-int8` (that fp32 export through `onnxruntime.quantization.quantize_dynamic`, QInt8
weights, after ONNX Runtime's `quant_pre_process`; unavailable where no node quantises; its
difference from torch eager is recorded as information, not a gate: it is not exact).
"""

from __future__ import annotations

import contextlib
import logging
import time
from pathlib import Path

from mpbench.core.errors import MpbenchError, first_line
from mpbench.profile.runtimes.engine import OrtEngine, parity, parity_details, require_parity
from mpbench.profile.runtimes.registry import RuntimeUnavailable, register_runtime
from mpbench.profile.settings import PARITY_AGENTS, PARITY_TOLERANCE

ORT, ORT_INT8 = "onnxruntime", "onnxruntime-int8"
#: Words in the op types `quantize_dynamic` writes (MatMulInteger, DynamicQuantizeLinear, ...).
QUANTISED_OPS = ("Integer", "Quant")


def _sessions(path: Path, threads: tuple[int, ...]) -> tuple[dict, object]:
    """Sessions of `path` per thread count, and one without the memory arena for memory."""
    from mpbench.profile.onnx import ort_session

    sessions = {t: ort_session(path, t) for t in threads}
    return sessions, ort_session(path, 1, cpu_mem_arena=False)


def _export(model, workdir: Path, stem: str) -> dict:
    """The fp32 export of `model` (dynamic agents and batch) as details."""
    from dataclasses import asdict

    from mpbench.profile.onnx import export_onnx

    name = getattr(model, "name", type(model).__name__)
    return asdict(export_onnx(model, workdir / f"{name}{stem}.onnx", dynamic_batch=True))


@register_runtime(ORT, exact=True, description="ONNX Runtime (fp32) on the dynamo export")
def onnxruntime(model, workdir, device, threads) -> OrtEngine:
    start = time.perf_counter()
    export = _export(model, workdir, "")
    sessions, memory = _sessions(Path(export["path"]), threads)
    engine = OrtEngine(ORT, True, sessions, memory, prepare_s=time.perf_counter() - start)
    result = parity(model, engine, PARITY_AGENTS)
    engine.details.update(export=export, parity=parity_details(result))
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


@register_runtime(
    ORT_INT8,
    exact=False,
    description="ONNX Runtime on the export's dynamic int8 quantisation (QInt8 weights)",
)
def onnxruntime_int8(model, workdir, device, threads) -> OrtEngine:
    start = time.perf_counter()
    export = _export(model, workdir, "-fp32")
    src = Path(export["path"])
    quant = quantise(src, src.with_name(src.stem.removesuffix("-fp32") + "-int8.onnx"))
    if not quant["quantised_nodes"]:
        name = getattr(model, "name", type(model).__name__)
        raise RuntimeUnavailable(f"{ORT_INT8}: nothing in model {name}'s graph quantises")
    sessions, memory = _sessions(Path(quant["path"]), threads)
    engine = OrtEngine(ORT_INT8, False, sessions, memory, prepare_s=time.perf_counter() - start)
    result = parity(model, engine, PARITY_AGENTS)
    engine.details.update(export=export, quantisation=quant, vs_eager=parity_details(result))
    return engine
