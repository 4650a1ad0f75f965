"""Whether a timed cell can be trusted: spread and drift of its samples (in the style of pyperf),
and the multi-thread collapse.

- `spread` = IQR / median of all samples: how wide one measurement is;
- `drift` = (largest - smallest median of one interleaved round) / median of all samples: how
  much the machine changed while it was measured (NaN with one round).

Where a system of a cell is above either threshold (`TimingSettings.max_spread`, `max_drift`),
`time_interleaved` re-measures every system of the cell together (the earlier attempts kept)
and marks a system unstable if it still is. A cell timed with several threads whose p50
is `thread_collapse_ratio` times its 1-thread p50 or more is marked as well
(`mpbench.run.cost.marks.mark_thread_collapse`, run on the records of a suite, where both
cells are known): more threads
can add synchronisation, a few microseconds, never 50 %; what does is threads waiting for a core
another process holds (the "2-thread collapse" of a loaded machine).
"""

from __future__ import annotations

import math

import numpy as np

P50, UNSTABLE, THREAD_RATIO = "latency_p50_ms", "latency_unstable", "latency_thread_ratio"


def spread(samples_ms: np.ndarray) -> float:
    """IQR / median of (S,) samples; NaN where the median is 0."""
    s = np.asarray(samples_ms, dtype=np.float64)
    p25, p50, p75 = np.percentile(s, [25, 50, 75])
    return float((p75 - p25) / p50) if p50 > 0 else math.nan


def drift(samples_ms: np.ndarray, rounds: int) -> float:
    """(largest - smallest per-round median) / overall median of (S,) samples in round order,
    split into `rounds` consecutive blocks; NaN for one round or a median of 0."""
    s = np.asarray(samples_ms, dtype=np.float64)
    if rounds < 2 or len(s) < rounds:
        return math.nan
    medians = [float(np.median(b)) for b in np.array_split(s, rounds)]
    mid = float(np.median(s))
    return (max(medians) - min(medians)) / mid if mid > 0 else math.nan


def is_unstable(spread_: float, drift_: float, max_spread: float, max_drift: float) -> bool:
    """Above either threshold (a NaN is no evidence either way)."""
    return bool(spread_ > max_spread or drift_ > max_drift)


def thread_collapse(p50_ms: float, one_thread_p50_ms: float, ratio: float) -> bool:
    """Whether a multi-thread p50 is `ratio` times the same system's 1-thread p50 or more."""
    return one_thread_p50_ms > 0 and p50_ms >= ratio * one_thread_p50_ms
