"""Timing and peak memory of a call on a CUDA device: what `time_interleaved(..., device=)` uses
there instead of the CPU clock and the resident set.

A call's kernels run asynchronously, so a CPU clock read after `fn()` returns measures the
launch, not the work. Here the device is synchronised first (nothing of an earlier call is still
running), CUDA events are recorded around the call and the end event is waited for; its elapsed
time is the device's. Peak memory is `torch.cuda.max_memory_allocated` after
`torch.cuda.reset_peak_memory_stats`, less what was allocated before: the tensors one call adds,
as the caching allocator counts them (not its reserved pool).

Not yet run on a GPU (none on the machines this was written on): the tests drive these paths
through fakes of `torch.cuda`.
"""

from __future__ import annotations

from collections.abc import Callable

from mpbench.core.device import synchronize

_MIB = 1024 * 1024
METHOD = "cuda"  #: `LatencyStats.mem_method` of a peak measured here


def cuda_timed(fn: Callable[[], object], device) -> int:
    """Nanoseconds one call of `fn` keeps `device` busy (CUDA events, after a synchronise)."""
    import torch

    synchronize(device)
    start = torch.cuda.Event(enable_timing=True)
    end = torch.cuda.Event(enable_timing=True)
    start.record()
    fn()
    end.record()
    end.synchronize()
    return round(start.elapsed_time(end) * 1e6)  # elapsed_time is in ms


def cuda_peak_memory_mb(fn: Callable[[], object], device) -> tuple[float, str]:
    """(device memory one call of `fn` adds at its peak, MiB; "cuda")."""
    import torch

    synchronize(device)
    torch.cuda.reset_peak_memory_stats(device)
    before = torch.cuda.memory_allocated(device)
    fn()
    synchronize(device)
    peak = torch.cuda.max_memory_allocated(device)
    return max(peak - before, 0) / _MIB, METHOD
