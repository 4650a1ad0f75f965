"""`mpbench profile MODEL --device cuda`: the module's latency per agent count on that device,
after the MAC breakdown (which does not depend on the device, so is counted on the CPU).

Timed as the latency suite times torch eager (`torch_call` under `time_interleaved`, CUDA events
and peak device memory there), with the QUICK repetitions: a look, not a figure to quote.
"""

from __future__ import annotations

from collections.abc import Sequence

from tabulate import tabulate

from mpbench.core.device import device_label
from mpbench.core.errors import MpbenchError


def device_latency_text(name: str, ns: Sequence[int], device, task=None) -> str:
    """A table of p50 / p90 (ms), spread and peak memory (MiB) of `name`'s module at each N of
    `ns` on `device`, one scene (B = 1)."""
    from mpbench.core.task import resolve_task
    from mpbench.models.registry import create_model
    from mpbench.profile.timing import QUICK, time_interleaved, torch_call

    model = create_model(name, task=resolve_task(task))
    if not hasattr(model, "module") or not hasattr(model, "example_inputs"):
        raise MpbenchError(f"model {name} has no torch module to time on {device}")
    systems = {n: torch_call(model.module, model.example_inputs(n), device) for n in ns}
    stats = time_interleaved(systems, QUICK, device=device)
    rows = [
        [n, f"{s.p50_ms:.3f}", f"{s.p90_ms:.3f}", f"{s.spread:.2f}", f"{s.peak_mem_mb:.2f}"]
        for n, s in stats.items()
    ]
    headers = ["N", "p50 (ms)", "p90 (ms)", "spread", "peak MiB"]
    title = f"\nLatency of the module on {device_label(device) or device} (torch eager, quick)\n"
    return title + tabulate(rows, headers, tablefmt="simple") + "\n"
