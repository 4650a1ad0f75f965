"""The allocator setting for training: a large block comes from the heap, which keeps what is
freed, not from a mapping of its own that is unmapped when freed."""

from __future__ import annotations

import platform
import subprocess
import sys

import pytest

IN_HEAP = """
import numpy as np
{setup}
a = np.ones(64 * 2**20 // 8)  # 64 MB, over glibc's largest mmap threshold
at = a.ctypes.data
for line in open("/proc/self/maps"):
    if line.rstrip().endswith("[heap]"):
        lo, hi = (int(x, 16) for x in line.split()[0].split("-"))
        print(lo <= at < hi)
        break
else:
    print(False)
"""


def _in_heap(setup: str) -> bool:
    out = subprocess.run([sys.executable, "-c", IN_HEAP.format(setup=setup)],
                         capture_output=True, text=True, check=True).stdout  # fmt: skip
    return out.strip() == "True"


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's mallopt only")
def test_large_blocks_come_from_the_heap():
    assert not _in_heap("")  # glibc's default: a mapping of its own
    kept = "from mpbench.train.memory import keep_freed_memory\nassert keep_freed_memory()"
    assert _in_heap(kept)
