"""The ONNX check: the module exported as the onnxruntime runtime exports it (`export_onnx`,
dynamic agent and batch axes), then run by ONNX Runtime against torch eager at every checked
agent count (`check_parity`). A failed export gets one line naming the construct torch's text
points at, where it does, and the static-shape option."""

from __future__ import annotations

import re
import tempfile
from pathlib import Path

from mpbench.check.items import FAIL, PASS, SKIP, Checklist
from mpbench.check.subject import Subject
from mpbench.core.errors import MpbenchError, first_line

STATIC = "--onnx-shapes static (one graph per agent count)"
#: torch.export's "inferred a static shape of N for dimension inputs['x'].shape[A]"
_SPECIALISED = re.compile(r"static shape of (\d+) for dimension inputs\['(\w+)'\]\.shape\[(\d+)\]")
#: the user's line torch names: 'File "f.py", line N, in fn' then the code
_CALL = re.compile(r'File "([^"]+)", line (\d+), in \w+\s*\n\s*(.+)')


def _source_line(text: str) -> str:
    """` at f.py:29 (if x.max() > 1)` where torch's text names the call that raised, else ''."""
    hits = _CALL.findall(text)
    if not hits:
        return ""
    path, line, code = hits[-1]
    return f" at {Path(path).name}:{line} ({code.strip()[:80]})"


def export_hint(text: str) -> str:
    """What to change, from the exporter's whole text (the exception and its cause)."""
    text = re.sub(r"\x1b\[[0-9;]*m", "", text)
    if "fake tensor" in text:
        return (
            "a tensor made in forward from Python data or kept on the module between calls "
            "(torch.tensor(...), a per-scene Python loop) became a constant of the export: "
            f"build it from the inputs with torch ops or register a buffer; or use {STATIC}"
        )
    m = _SPECIALISED.search(text)
    if m:
        size, name, axis = m.groups()
        what = "batch" if axis == "0" else "agent"
        return (
            f"the {what} axis {axis} of input {name!r} was fixed at {size}: a Python loop over "
            f"it (for i in range(x.shape[{axis}])) or its size taken as a Python int; "
            f"vectorise over it (masks, batched ops), or use {STATIC}"
        )
    if "data-dependent" in text or "GuardOnDataDependent" in text:
        return (
            f"control flow on a tensor's values{_source_line(text)} (if/while on a tensor, "
            ".item(), bool()): compute both branches and pick with torch.where or a mask; "
            f"{STATIC} does not help, the branch depends on values"
        )
    if "instead of keeping it dynamic" in text:
        return (
            "the module fixed a dynamic axis: a size read as a Python int or a shape built "
            f"from constants; derive sizes from the inputs (x.shape[1] as is), or use {STATIC}"
        )
    return (
        "see torch.export's message; a per-scene or per-agent Python loop is the usual cause; "
        f"or use {STATIC}"
    )


def _whole_text(e: BaseException) -> str:
    """`e` and every exception it was raised from or during, as text."""
    parts, seen = [], set()
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        parts.append(str(e))
        e = e.__cause__ or e.__context__
    return "\n".join(parts)


def _quiet_export(model, path: Path):
    """`export_onnx` as the onnxruntime runtime calls it, torch's log lines kept, not printed."""
    import contextlib
    import io

    from mpbench.profile.onnx import export_onnx
    from mpbench.profile.runtimes.dynamo import quiet_logs

    with quiet_logs(), contextlib.redirect_stdout(io.StringIO()):
        return export_onnx(model, path, dynamic_batch=True)


def check_export(s: Subject, out: Checklist) -> None:
    """Item "ONNX export": exported with dynamic agents and batch, and equal to torch eager in
    ONNX Runtime within the parity tolerance at every checked agent count."""
    from mpbench.profile.onnx import check_parity, ort_session

    if not s.torch:
        out.add("ONNX export", SKIP, "not a torch model: nothing to export")
        return
    if not s.settings.export:
        out.add("ONNX export", SKIP, "--no-export")
        return
    with tempfile.TemporaryDirectory(prefix="mpbench-check-") as tmp:
        try:
            info = _quiet_export(s.model, Path(tmp) / f"{s.name}.onnx")
        except Exception as e:
            said = str(e) if isinstance(e, MpbenchError) else f"export failed ({first_line(e)})"
            line = (
                said
                if "--onnx-shapes" in said
                else f"{said}; to fix: {export_hint(_whole_text(e))}"
            )
            out.add("ONNX export", FAIL, line)
            return
        try:
            result = check_parity(s.model, ort_session(info.path, threads=1), s.counts)
        except MpbenchError as e:
            out.add("ONNX export", FAIL, f"exported, but ONNX Runtime fails: {e}")
            return
    tol = s.settings.parity_tolerance
    if not result.ok(tol):
        worst = max(result.points, key=lambda p: max(p.traj_max_abs_m, p.logits_max_abs))
        line = (
            f"ONNX Runtime differs from torch eager by up to {result.traj_max_abs_m:.3g} m and "
            f"{result.logits_max_abs:.3g} in scores (at {worst.n_agents} agents; tolerance "
            f"{tol:g} relative): the onnxruntime runtime will refuse it; to fix: look for ops "
            "whose export changes their numerics (in-place updates, random ops, int overflow)"
        )
        out.add("ONNX export", FAIL, line)
        return
    line = (
        f"dynamic agents and batch, opset {info.opset}; ONNX Runtime = torch eager within "
        f"{tol:g} at {s.counts_text()}"
    )
    out.add("ONNX export", PASS, line)
