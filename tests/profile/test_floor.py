"""The GEMM floor: well-formed measurements and exact floor arithmetic (not this machine's
speed)."""

from __future__ import annotations

import pytest
import torch

from mpbench.profile.floor import GemmPeak, floor_ms, gemm_peak


def test_gemm_peak_measures_every_rep():
    before = torch.get_num_threads()
    peak = gemm_peak(threads=1, size=128, reps=7, warmup=1)
    assert (peak.size, peak.threads, peak.reps) == (128, 1, 7)
    assert all(g > 0 for g in peak.samples_gflops)
    assert peak.best_gflops == max(peak.samples_gflops)
    assert 0 < peak.median_gflops <= peak.best_gflops
    assert torch.get_num_threads() == before


def test_floor_ms_is_flops_over_the_best_throughput():
    peak = GemmPeak(
        size=1, threads=1, samples_gflops=(50.0, 100.0), median_gflops=75.0, best_gflops=100.0
    )
    assert floor_ms(2e9, peak) == pytest.approx(20.0)
    assert floor_ms(0, peak) == 0
    with pytest.raises(ValueError):
        floor_ms(-1, peak)
    with pytest.raises(ValueError):
        gemm_peak(size=0)
