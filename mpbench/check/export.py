"""The ONNX check: the module exported as the onnxruntime runtime exports it (`export_onnx`,
dynamic agent and batch axes), then run by ONNX Runtime against torch eager at every checked
agent count (`check_parity`). A failed export is one line: `export_onnx`'s own (the construct
torch's text shows, what to change), the user's line torch points at where it names one, and
whether the static-shape export (`--onnx-shapes static`) works instead."""

from __future__ import annotations

import re
import tempfile
from pathlib import Path

from mpbench.check.items import FAIL, PASS, SKIP, Checklist
from mpbench.check.subject import Subject
from mpbench.core.errors import MpbenchError, first_line
from mpbench.profile.settings import STATIC

STATIC_OPTION = "--onnx-shapes static: one graph per agent count"

#: the user's line torch names: 'File "f.py", line N, in fn' then the code
_CALL = re.compile(r'File "([^"]+)", line (\d+), in \w+\s*\n\s*(.+)')


def source_line(text: str) -> str:
    """`torch points at f.py:29 (if x.max() > 1:)` where torch's text names the user's call
    that raised, else ''."""
    hits = _CALL.findall(re.sub(r"\x1b\[[0-9;]*m", "", text))
    if not hits:
        return ""
    path, line, code = hits[-1]
    return f"torch points at {Path(path).name}:{line} ({code.strip()[:80]})"


def _whole_text(e: BaseException) -> str:
    """`e` and every exception it was raised from or during, as text."""
    parts, seen = [], set()
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        parts.append(str(e))
        e = e.__cause__ or e.__context__
    return "\n".join(parts)


def _quiet_export(model, path: Path, **options):
    """`export_onnx(model, path, **options)`, torch's log lines and printed graphs kept, not
    shown."""
    import contextlib
    import io

    from mpbench.profile.onnx import export_onnx
    from mpbench.profile.runtimes.dynamo import quiet_logs

    with (
        quiet_logs(),
        contextlib.redirect_stdout(io.StringIO()),
        contextlib.redirect_stderr(io.StringIO()),
    ):
        return export_onnx(model, path, **options)


def failed_line(s: Subject, e: BaseException, folder: Path) -> str:
    """The line of a failed dynamic export: export_onnx's own (what to change), the user's
    line torch points at, and whether a static export (`--onnx-shapes static`) works."""
    said = str(e) if isinstance(e, MpbenchError) else f"ONNX export failed ({first_line(e)})"
    where = source_line(_whole_text(e))
    try:
        _quiet_export(s.model, folder / f"{s.name}-static.onnx", shapes=STATIC)
        static = f"a static export works ({STATIC_OPTION})"
    except Exception as e2:
        static = f"a static export fails too ({first_line(e2)[:120]})"
    return "; ".join(p for p in (said, where, static) if p)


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
            info = _quiet_export(s.model, Path(tmp) / f"{s.name}.onnx", dynamic_batch=True)
        except Exception as e:
            out.add("ONNX export", FAIL, failed_line(s, e, Path(tmp)))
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
