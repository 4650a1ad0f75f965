"""The torch.compile check: the module compiled as the torch-compile runtime compiles it
(`dynamic=True`, inductor, its options), called at every checked agent count with dynamo's
counters read around each call (`mpbench.profile.runtimes.dynamo.watch`), and compared with
eager. Compiling fails outright, or differs from eager beyond the parity tolerance: a failure
(the runtime would refuse it). Graph breaks, frames left to eager and recompiles at a new agent
count: warnings (it runs, slower or partly in eager, and the latency tables mark it)."""

from __future__ import annotations

import numpy as np

from mpbench.check.items import FAIL, PASS, SKIP, WARN, Checklist
from mpbench.check.subject import Subject
from mpbench.core.errors import first_line

#: Reasons named in a warning line, at most.
SHOWN_REASONS = 2


def _call_order(counts: tuple[int, ...]) -> list[int]:
    """Counts above 1 first, then 1: torch specialises a size of 1, so one agent is a graph of
    its own whatever the order, and only a recompile between larger counts means a size was
    baked in."""
    return sorted(n for n in counts if n > 1) + [n for n in counts if n == 1]


def _max_scaled(got, ref) -> float:
    """Largest |compiled - eager| over both outputs, relative to each output's largest
    magnitude where that is over 1 (`ParityResult.ok`'s rule)."""
    worst = 0.0
    for a, b in zip(got, ref, strict=True):
        a, b = a.detach().double().numpy(), b.detach().double().numpy()
        scale = max(1.0, float(np.max(np.abs(b), initial=0.0)))
        worst = max(worst, float(np.max(np.abs(a - b), initial=0.0)) / scale)
    return worst


def _compile_calls(s: Subject):
    """Compile and call at each count: ({count: DynamoCounts of its first call}, the largest
    scaled difference from eager, the warning lines torch logged)."""
    import torch

    from mpbench.profile.runtimes.dynamo import watch
    from mpbench.profile.runtimes.torch_runtimes import COMPILE_OPTIONS

    torch._dynamo.reset()
    module = s.model.module.eval()
    compiled = torch.compile(module, dynamic=True, options=COMPILE_OPTIONS)
    per_count, worst, logs = {}, 0.0, []
    for n in _call_order(s.counts):
        inputs = s.model.example_inputs(n)
        with watch() as seen, torch.inference_mode():
            got = compiled(*inputs)
        with torch.inference_mode():
            ref = module(*inputs)
        per_count[n], logs = seen.counts, logs + seen.logs
        worst = max(worst, _max_scaled(got, ref))
    return per_count, worst, logs


def _warning(per_count: dict, order: list[int]) -> str | None:
    """The warning line of what dynamo did, or None if it compiled one graph per shape."""
    from mpbench.profile.runtimes.dynamo import DynamoCounts

    total = DynamoCounts()
    for c in per_count.values():
        total = total.plus(c)
    parts = []
    if total.graph_breaks:
        parts.append(f"{total.graph_breaks} graph break(s)")
    if total.failed_frames:
        parts.append(f"{total.failed_frames} frame(s) left to eager (the tables mark it fell back)")
    larger = [n for n in order[1:] if n > 1 and per_count[n].graphs]
    if larger:
        at = ", ".join(map(str, larger))
        parts.append(f"recompiled at {at} agents (a size was baked in: a guard on a shape)")
    if not parts:
        return None
    top = sorted(total.reasons.items(), key=lambda kv: -kv[1])[:SHOWN_REASONS]
    why = "; ".join(r for r, _ in top)
    fix = (
        "move the untraceable call out of forward or replace it with torch ops (dynamo cannot "
        "trace nn.LSTM, .item(), numpy, print)"
    )
    return ", ".join(parts) + (f" ({why})" if why else "") + f"; to improve: {fix}"


def check_compile(s: Subject, out: Checklist) -> None:
    """Item "torch.compile" (see the module docstring)."""
    if not s.torch:
        out.add("torch.compile", SKIP, "not a torch model: nothing to compile")
        return
    if not s.settings.compile:
        out.add("torch.compile", SKIP, "--no-compile")
        return
    try:
        per_count, worst, _ = _compile_calls(s)
    except Exception as e:
        fix = "make forward traceable (no Python side effects, no data-dependent shapes)"
        out.add("torch.compile", FAIL, f"compiling failed: {first_line(e)}; to fix: {fix}")
        return
    tol = s.settings.parity_tolerance
    if worst >= tol:
        line = (
            f"compiled output differs from eager by {worst:.3g} (relative, tolerance {tol:g}): "
            "the torch-compile runtime will refuse it; to fix: look for in-place updates of "
            "inputs or buffers and random ops in forward"
        )
        out.add("torch.compile", FAIL, line)
        return
    order = _call_order(s.counts)
    graphs = sum(c.graphs for c in per_count.values())
    warning = _warning(per_count, order)
    if warning is not None:
        out.add("torch.compile", WARN, warning)
        return
    line = f"{graphs} graph(s) over {s.counts_text()}, no break, equal to eager within {tol:g}"
    out.add("torch.compile", PASS, line)
