"""glibc's allocator set for training: freed memory reused, not mapped afresh every step.

A training step allocates activations of tens of megabytes (VectorNet, a batch of 64 synthetic
scenes: about 100 MB a subgraph layer). glibc serves every block above its mmap threshold (32 MB
at most) with a fresh mapping and unmaps it when freed, so each step faults its activations in
and the kernel zeroes them again. On that VectorNet batch, 6 forward and backward passes on 1
thread took 2.93 s of system time and 1.13 M minor page faults; with `keep_freed_memory`, 0.64 s
and 0.26 M (wall 11.1 -> 7.8 s, on a machine busy with two trainings).

`keep_freed_memory()` turns mmap off for the process's allocations (M_MMAP_MAX 0) and never
trims the heap (M_TRIM_THRESHOLD), so a freed block serves the next request of its size. It
costs memory: the process keeps its peak until it exits, and the heap fragments, so the peak
grows with the epochs. `lstm_mhsa_goals` at the AV2 task, 1,000 synthetic scenes, 6 epochs:
2.3 GB against 0.77 GB with trimming off alone; on 4,000 scenes, peaks of 12.7 to 16.2 GB
(with trimming off alone, mmap on, VectorNet pays 74 s of system time against 2.9 s for 3
epochs of 1,000 scenes instead). It changes the whole process, so `mpbench train` and the
training benchmarks call it, not the library's `train()`.
"""

from __future__ import annotations

import ctypes
import ctypes.util

M_TRIM_THRESHOLD, M_MMAP_MAX = -1, -4  #: mallopt parameters, glibc's malloc.h
NEVER_TRIM = 2**31 - 1  #: bytes of free memory at the heap's top before it is given back


def keep_freed_memory() -> bool:
    """Set glibc's malloc as the module docstring says; False (nothing changed) elsewhere."""
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError, TypeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return bool(mallopt(M_MMAP_MAX, 0)) and bool(mallopt(M_TRIM_THRESHOLD, NEVER_TRIM))
