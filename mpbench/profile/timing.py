"""Wall-clock latency of zero-argument calls, measured interleaved so that drift hits all alike.

`time_interleaved(systems, settings)` warms every system up, sizes each one's repetitions from
its warm-up time, then measures in rounds: each round runs every system one block of calls, the
systems in a seeded shuffled order, so A and B share the same minutes of a noisy machine. Every
call is timed alone with `time.perf_counter_ns` (on a CUDA device: with CUDA events after
a synchronisation, `mpbench.profile.device_timing`).

Stability, in the style of pyperf (`mpbench.profile.stability`): each system's samples are kept
in round order, so that its `spread` (IQR / median) and `drift` (range of the per-round medians /
median) are known. Where one system of the cell (the systems measured together) is above
`max_spread` or `max_drift`, every system of the cell is measured again, together, up to
`remeasure` times, so that the numbers kept (the last attempt's, all of one measurement) are
of the same minutes whatever their ratio; each system's earlier attempts are kept in
`LatencyStats.earlier`, `attempts` counts them all, and a system still above is `unstable`. The
thresholds come from this machine (2 cores, shared): steady runs (idle, or one steady busy
neighbour, OMP_WAIT_POLICY=PASSIVE) gave spreads of 0.07-0.20 and drifts of 0.10-0.15 for
set_transformer and lstm_mhsa at N = 1 and 10, 1 and 2 threads; runs while other people's jobs
came and went gave 0.3-2.2 for both; torch's default spinning OpenMP pool under one busy
neighbour 0.5-1.9 (and 2-thread calls ~150 times slower). Hence 0.25 for both.

Peak memory is measured in separate calls after the timed ones, never inside them: on Linux,
writing "5" to /proc/self/clear_refs resets VmHWM (the peak resident set), so a call's peak is
VmHWM after it minus VmRSS before it (`mem_method = "vmhwm"`). Before each such call the
garbage collector's young generations are collected (a full collection costs ~0.3 s with a
loaded run in memory, and tensors are freed by reference counting anyway) and glibc's
`malloc_trim` returns freed heap, so memory the allocator kept from earlier calls is not
silently reused; arenas of other allocators (ONNX Runtime's) are kept and count as already
resident. Where /proc is not writable, tracemalloc's peak is used
(`"tracemalloc"`): it sees Python and numpy allocations only, not torch's or ONNX Runtime's.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import functools
import gc
import math
import os
import time
import tracemalloc
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace

import numpy as np

from mpbench.core.device import is_cuda
from mpbench.profile.stability import drift, is_unstable, spread

_STATUS = "/proc/self/status"
_CLEAR_REFS = "/proc/self/clear_refs"
_MIB = 1024 * 1024
YOUNG_GENERATIONS = 1  #: `gc.collect(1)`: generations 0 and 1, before each memory call


@dataclass(frozen=True)
class TimingSettings:
    """How long and how often to measure; see FULL and QUICK."""

    warmup_calls: int = 5  #: untimed calls per system first (>= 1: they size the repetitions)
    min_reps: int = 25  #: timed calls per system, at least
    max_reps: int = 400  #: timed calls per system, at most
    min_time_s: float = 0.5  #: measured time per system, seconds, aimed for within the bounds
    rounds: int = 5  #: interleaved rounds; each system's reps are split into this many blocks
    memory_calls: int = 1  #: separate calls measured for peak memory (0: not measured)
    seed: int = 0  #: of the shuffled order of the systems in each round
    max_spread: float = 0.25  #: IQR / median above which a system is re-measured (docstring)
    max_drift: float = 0.25  #: range of per-round medians / median above which, likewise
    remeasure: int = 2  #: further measurements of a cell with an unstable system, at most
    #: a multi-thread p50 this many times the 1-thread p50 or more is a collapse (`stability`)
    thread_collapse_ratio: float = 1.5

    def __post_init__(self) -> None:
        if self.warmup_calls < 1 or self.rounds < 1 or self.memory_calls < 0:
            raise ValueError("TimingSettings: warmup_calls and rounds >= 1, memory_calls >= 0")
        if self.remeasure < 0 or min(self.max_spread, self.max_drift) <= 0:
            raise ValueError("TimingSettings: remeasure >= 0, max_spread and max_drift > 0")
        if not 1 <= self.min_reps <= self.max_reps:
            raise ValueError("TimingSettings: need 1 <= min_reps <= max_reps")

    def reps_for(self, call_s: float) -> int:
        """Timed calls for a system whose call takes `call_s` seconds: `min_time_s` worth within
        [min_reps, max_reps], rounded up to whole blocks of `rounds`."""
        want = math.ceil(self.min_time_s / max(call_s, 1e-9))
        reps = min(max(want, self.min_reps), self.max_reps)
        return math.ceil(reps / self.rounds) * self.rounds


#: Stable medians for a committed run: a sweep of ~400 systems (8 models x 10 agent counts x ~5
#: runtimes) takes about 0.5-1 s each, under 10 minutes on 2 cores.
FULL = TimingSettings()
#: CI-sized: a handful of calls, for tests and smoke runs; unstable cells marked, not re-measured.
QUICK = TimingSettings(
    warmup_calls=1, min_reps=4, max_reps=8, min_time_s=0.0, rounds=2, remeasure=0
)


@dataclass(frozen=True)
class LatencyStats:
    """Latency of one system over `reps` timed calls, milliseconds (numpy's linear-interpolated
    percentiles), and the peak resident memory one call adds, MiB (`mem_method` says how it was
    measured: "vmhwm", "tracemalloc", "cuda" (`torch.cuda.max_memory_allocated`) or "none").
    `spread` and `drift` are those of the samples kept (`mpbench.profile.stability`),
    `attempts` how many measurements of its cell were made (the samples kept are the last's),
    `earlier` a summary of each earlier one (`summary`), `unstable` whether the last one was
    still above a threshold."""

    reps: int
    p50_ms: float
    p90_ms: float
    p99_ms: float
    iqr_ms: float  #: p75 - p25
    mean_ms: float
    min_ms: float
    peak_mem_mb: float
    mem_method: str
    spread: float = math.nan  #: IQR / median
    drift: float = math.nan  #: (largest - smallest per-round median) / median
    attempts: int = 1
    unstable: bool = False
    earlier: tuple[dict, ...] = ()  #: `summary()` of each earlier attempt, in order

    def summary(self) -> dict:
        """One attempt in brief, for the run's details: its p50, p90, spread, drift, calls."""
        keys = ("p50_ms", "p90_ms", "spread", "drift", "reps")
        return {k: getattr(self, k) for k in keys}

    @classmethod
    def of(
        cls,
        samples_ms: np.ndarray,
        peak_mem_mb: float = math.nan,
        mem_method: str = "none",
        rounds: int = 1,
    ) -> LatencyStats:
        """Stats of (S,) samples in the order measured, `rounds` equal consecutive blocks."""
        s = np.asarray(samples_ms, dtype=np.float64)
        if s.ndim != 1 or not len(s):
            raise ValueError("LatencyStats.of needs a non-empty 1-d array of samples")
        p25, p50, p75, p90, p99 = np.percentile(s, [25, 50, 75, 90, 99])
        return cls(
            reps=len(s),
            p50_ms=float(p50),
            p90_ms=float(p90),
            p99_ms=float(p99),
            iqr_ms=float(p75 - p25),
            mean_ms=float(s.mean()),
            min_ms=float(s.min()),
            peak_mem_mb=float(peak_mem_mb),
            mem_method=mem_method,
            spread=spread(s),
            drift=drift(s, rounds),
        )

    def above(self, settings: TimingSettings) -> bool:
        """Whether the spread or drift is above the thresholds of `settings`."""
        return is_unstable(self.spread, self.drift, settings.max_spread, settings.max_drift)


def schedule(blocks: dict[str, int], rounds: int, seed: int) -> list[tuple[str, int]]:
    """The timed plan: per round, every system once as (name, calls in its block), in an order
    shuffled by a generator seeded with `seed`."""
    rng = np.random.default_rng(seed)
    names = list(blocks)
    order = [rng.permutation(len(names)) for _ in range(rounds)]
    return [(names[i], blocks[names[i]]) for perm in order for i in perm]


_clock_ns = time.perf_counter_ns  #: the CPU clock (a module name, so tests can fake it)


def _timed(fn: Callable[[], object]) -> int:
    start = _clock_ns()
    fn()
    return _clock_ns() - start


def _measure(
    systems: dict[str, Callable[[], object]],
    blocks: dict[str, int],
    settings: TimingSettings,
    seed: int,
    timed: Callable[[Callable[[], object]], int],
) -> dict[str, np.ndarray]:
    """One interleaved measurement: per system, its samples (ms) in round order."""
    samples: dict[str, list[int]] = {n: [] for n in systems}
    for name, calls in schedule({n: blocks[n] for n in systems}, settings.rounds, seed):
        fn, out = systems[name], samples[name]
        for _ in range(calls):
            out.append(timed(fn))
    return {n: np.array(v, dtype=np.float64) * 1e-6 for n, v in samples.items()}


def time_interleaved(
    systems: dict[str, Callable[[], object]],
    settings: TimingSettings = FULL,
    memory_systems: dict[str, Callable[[], object]] | None = None,
    device=None,
) -> dict[str, LatencyStats]:
    """Latency of each zero-argument call in `systems`, measured interleaved and re-measured
    where unstable (module docstring); the dict keeps the systems' order. `memory_systems` may
    give, per name, a stand-in whose calls are measured for peak memory instead (warmed up
    first): an ONNX Runtime session without its memory arena, say, since the arena keeps its
    warm-up peak and a timed session then shows ~0 MiB a call. `device`: a CUDA device times
    with CUDA events and measures `torch.cuda.max_memory_allocated`; None or the CPU as before."""
    if not systems:
        return {}
    timed, peak = _timed, peak_memory_mb
    if is_cuda(device):
        from mpbench.profile import device_timing

        timed = functools.partial(device_timing.cuda_timed, device=device)
        peak = functools.partial(device_timing.cuda_peak_memory_mb, device=device)
    warm_s = {}
    for name, fn in systems.items():
        warm_ns = [timed(fn) for _ in range(settings.warmup_calls)]
        warm_s[name] = float(np.median(warm_ns)) * 1e-9
    blocks = {n: settings.reps_for(s) // settings.rounds for n, s in warm_s.items()}
    stats, earlier = _attempts(systems, blocks, settings, timed)
    stand_ins = memory_systems or {}
    out = {}
    for name, fn in systems.items():
        mem, method = _peak_of(stand_ins.get(name, fn), name in stand_ins, settings, peak)
        st = stats[name]
        out[name] = replace(
            st,
            peak_mem_mb=mem,
            mem_method=method,
            attempts=1 + len(earlier),
            unstable=st.above(settings),
            earlier=tuple(e[name] for e in earlier),
        )
    return out


def _attempts(
    systems: dict[str, Callable[[], object]],
    blocks: dict[str, int],
    settings: TimingSettings,
    timed: Callable[[Callable[[], object]], int],
) -> tuple[dict[str, LatencyStats], list[dict[str, dict]]]:
    """The cell measured until no system is above a threshold, at most 1 + `remeasure` times,
    every system each time: the last attempt's stats, and the summaries of the earlier ones."""

    def measured(attempt: int) -> dict[str, LatencyStats]:
        samples = _measure(systems, blocks, settings, settings.seed + attempt, timed)
        return {n: LatencyStats.of(v, rounds=settings.rounds) for n, v in samples.items()}

    stats, earlier = measured(0), []
    for attempt in range(1, settings.remeasure + 1):
        if not any(s.above(settings) for s in stats.values()):
            break
        earlier.append(
            {n: {**s.summary(), "unstable": s.above(settings)} for n, s in stats.items()}
        )
        stats = measured(attempt)
    return stats, earlier


def _peak_of(
    fn: Callable[[], object], cold: bool, settings: TimingSettings, peak: Callable
) -> tuple[float, str]:
    """The largest peak over `settings.memory_calls` calls of `fn` by `peak` (warmed up first if
    `cold`); (nan, "none") for none."""
    if not settings.memory_calls:
        return math.nan, "none"
    for _ in range(settings.warmup_calls if cold else 0):
        fn()
    peaks = [peak(fn) for _ in range(settings.memory_calls)]
    return max(p for p, _ in peaks), peaks[0][1]


# ---------------------------------------------------------------------------------- memory


def _status_kib(*keys: str) -> dict[str, int]:
    with open(_STATUS) as f:
        found = {k: int(v.split()[0]) for k, _, v in (ln.partition(":") for ln in f) if k in keys}
    return found


@functools.cache
def memory_method() -> str:
    """The peak-memory method that works here: "vmhwm" if this process may reset its peak RSS
    (/proc/self/clear_refs), else "tracemalloc"."""
    try:
        with open(_CLEAR_REFS, "w") as f:
            f.write("5")
        if len(_status_kib("VmHWM", "VmRSS")) == 2:
            return "vmhwm"
    except OSError:
        pass
    return "tracemalloc"


@functools.cache
def _libc() -> ctypes.CDLL | None:
    name = ctypes.util.find_library("c")
    try:
        return ctypes.CDLL(name) if name else None
    except OSError:
        return None


def _trim_heap() -> None:
    """Return freed heap to the system (glibc's malloc_trim), where there is one."""
    libc = _libc()
    if libc is not None and hasattr(libc, "malloc_trim"):
        libc.malloc_trim(0)


def peak_memory_mb(fn: Callable[[], object]) -> tuple[float, str]:
    """(peak resident memory one call of `fn` adds, MiB; the method used): see the module
    docstring."""
    method = memory_method()
    gc.collect(YOUNG_GENERATIONS)
    _trim_heap()
    if method == "vmhwm":
        with open(_CLEAR_REFS, "w") as f:
            f.write("5")
        before = _status_kib("VmRSS")["VmRSS"]
        fn()
        after = _status_kib("VmHWM")["VmHWM"]
        return max(after - before, 0) * 1024 / _MIB, method
    was_tracing = tracemalloc.is_tracing()
    if not was_tracing:
        tracemalloc.start()
    tracemalloc.reset_peak()
    base, _ = tracemalloc.get_traced_memory()
    fn()
    _, peak = tracemalloc.get_traced_memory()
    if not was_tracing:
        tracemalloc.stop()
    return (peak - base) / _MIB, method


# ---------------------------------------------------------------------------------- threads


@contextlib.contextmanager
def thread_limit(n: int) -> Iterator[None]:
    """Run with `n` torch intra-op threads and `n` BLAS / OpenMP threads (threadpoolctl), then
    restore both. Inter-op threads cannot be changed once torch has used them, so they are left
    alone."""
    import torch
    from threadpoolctl import threadpool_limits

    if n < 1:
        raise ValueError(f"thread_limit needs at least 1 thread, got {n}")
    old = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        with threadpool_limits(limits=n):
            yield
    finally:
        torch.set_num_threads(old)


def torch_call(module, inputs: tuple, device=None) -> Callable[[], object]:
    """A zero-argument call of `module(*inputs)` in eval mode under `torch.inference_mode()`,
    as `TorchModel.predict` runs it. On a CUDA `device` the module and inputs are moved there
    first (once) and the call returns without waiting for its kernels: `time_interleaved(...,
    device=)` synchronises around it."""
    import torch

    if is_cuda(device):
        module = module.to(device)
        inputs = tuple(x.to(device) if hasattr(x, "to") else x for x in inputs)
    module.eval()

    def call():
        with torch.inference_mode():
            return module(*inputs)

    return call


def load_average() -> list[float] | None:
    """The machine's 1, 5 and 15 minute load averages (`os.getloadavg`), None where unknown."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None
