"""This machine's compute floor: fp32 GEMM throughput, and the time a FLOP count needs at it.

A model of F FLOPs cannot run faster than F / (peak GEMM throughput): `floor_ms` gives that lower
bound, the yardstick beside which measured latencies show their overheads. The peak is measured
with `torch.mm` on square fp32 matrices under `thread_limit(threads)` (single-thread by default,
like the latency suite), each call timed alone after a warm-up. On a shared machine the samples
are noisy (100-170 GFLOP/s single-thread seen here), so both the median and the best are kept;
`floor_ms` uses the best, the fastest this machine was seen to multiply, so it is a floor.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from mpbench.profile.timing import thread_limit


@dataclass(frozen=True)
class FloorSettings:
    """Defaults of `gemm_peak`: 512 x 512 fits the caches and runs ~2 ms a call single-thread."""

    size: int = 512  #: rows = columns = inner dimension of the square matrices
    reps: int = 50  #: timed calls
    warmup: int = 5  #: untimed calls first
    seed: int = 0  #: of the matrices' content


SETTINGS = FloorSettings()


@dataclass(frozen=True)
class GemmPeak:
    """fp32 GEMM throughput over `reps` calls of (size x size) @ (size x size), GFLOP/s
    (2 size^3 FLOPs a call), with `threads` threads."""

    size: int
    threads: int
    samples_gflops: tuple[float, ...]
    median_gflops: float
    best_gflops: float

    @property
    def reps(self) -> int:
        return len(self.samples_gflops)


def gemm_peak(
    threads: int = 1,
    size: int = SETTINGS.size,
    reps: int = SETTINGS.reps,
    warmup: int = SETTINGS.warmup,
    seed: int = SETTINGS.seed,
) -> GemmPeak:
    """Measure the fp32 GEMM throughput of `torch.mm` with `threads` threads."""
    import torch

    if size < 1 or reps < 1 or warmup < 0:
        raise ValueError("gemm_peak needs size >= 1, reps >= 1, warmup >= 0")
    g = torch.Generator().manual_seed(seed)
    a, b = torch.randn(size, size, generator=g), torch.randn(size, size, generator=g)
    out = torch.empty(size, size)
    ns = []
    with thread_limit(threads), torch.inference_mode():
        for _ in range(warmup):
            torch.mm(a, b, out=out)
        for _ in range(reps):
            start = time.perf_counter_ns()
            torch.mm(a, b, out=out)
            ns.append(time.perf_counter_ns() - start)
    gflops = 2.0 * size**3 / np.maximum(np.array(ns, dtype=np.float64), 1.0)
    return GemmPeak(
        size=size,
        threads=threads,
        samples_gflops=tuple(float(x) for x in gflops),
        median_gflops=float(np.median(gflops)),
        best_gflops=float(gflops.max()),
    )


def floor_ms(flops: float, peak: GemmPeak) -> float:
    """The least time `flops` FLOPs take at the best measured GEMM throughput, milliseconds."""
    if flops < 0:
        raise ValueError(f"a FLOP count is not negative, got {flops}")
    return flops / (peak.best_gflops * 1e9) * 1e3
