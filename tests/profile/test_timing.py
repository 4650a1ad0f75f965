"""Timing: the stats' arithmetic, the interleaved schedule, peak memory and thread limits. No
assertion on how fast anything runs: these machines are shared and noisy."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from threadpoolctl import threadpool_info

from mpbench.profile import timing
from mpbench.profile.timing import (
    QUICK,
    LatencyStats,
    TimingSettings,
    peak_memory_mb,
    schedule,
    thread_limit,
    time_interleaved,
    torch_call,
)

MB50 = 50 * 1024 * 1024


def allocate_50mb() -> float:
    return float(np.ones(MB50 // 8).sum())


def test_stats_of_known_samples():
    s = LatencyStats.of(np.arange(1.0, 101.0), peak_mem_mb=3.0, mem_method="vmhwm")
    assert s.reps == 100
    assert s.p50_ms == pytest.approx(50.5)
    assert s.p90_ms == pytest.approx(90.1)
    assert s.p99_ms == pytest.approx(99.01)
    assert s.iqr_ms == pytest.approx(75.25 - 25.75)
    assert s.mean_ms == pytest.approx(50.5)
    assert s.min_ms == 1.0
    assert (s.peak_mem_mb, s.mem_method) == (3.0, "vmhwm")


def test_stats_refuse_no_samples():
    with pytest.raises(ValueError):
        LatencyStats.of(np.array([]))


def test_reps_follow_the_settings():
    s = TimingSettings(min_reps=10, max_reps=100, min_time_s=1.0, rounds=4)
    assert s.reps_for(1.0) == 12  # min_reps, rounded up to whole rounds
    assert s.reps_for(0.02) == 52  # 50 calls make a second
    assert s.reps_for(1e-6) == 100  # capped
    assert QUICK.reps_for(1e-6) <= 10 and QUICK.reps_for(10.0) >= 2
    with pytest.raises(ValueError):
        TimingSettings(min_reps=5, max_reps=4)


def test_schedule_runs_every_system_once_per_round_in_seeded_order():
    blocks = {name: i + 1 for i, name in enumerate("abcdef")}
    plan = schedule(blocks, rounds=6, seed=3)
    assert len(plan) == 36
    rounds = [plan[i : i + 6] for i in range(0, 36, 6)]
    for r in rounds:
        assert sorted(r) == sorted(blocks.items())
    assert len({tuple(n for n, _ in r) for r in rounds}) > 1  # shuffled, not one fixed order
    assert schedule(blocks, 6, seed=3) == plan
    assert schedule(blocks, 6, seed=4) != plan


def test_time_interleaved_follows_the_schedule():
    settings = TimingSettings(
        warmup_calls=2, min_reps=6, max_reps=6, min_time_s=0.0, rounds=3, memory_calls=1, seed=1
    )
    log: list[str] = []
    systems = {name: (lambda n=name: log.append(n)) for name in ("a", "b", "c")}
    stats = time_interleaved(systems, settings)
    warm, rest = log[:6], log[6:]
    assert warm == ["a", "a", "b", "b", "c", "c"]
    plan = schedule({n: 2 for n in systems}, rounds=3, seed=1)
    assert rest[:18] == [n for n, calls in plan for _ in range(calls)]
    assert rest[18:] == ["a", "b", "c"]  # one memory call each, after the timed ones
    assert list(stats) == ["a", "b", "c"]
    for s in stats.values():
        assert s.reps == 6
        assert 0 < s.min_ms <= s.p50_ms <= s.p90_ms <= s.p99_ms
        assert s.mem_method in ("vmhwm", "tracemalloc")


def test_time_interleaved_memory_stand_in_and_none():
    settings = TimingSettings(warmup_calls=1, min_reps=2, max_reps=2, min_time_s=0.0, rounds=1)
    stats = time_interleaved(
        {"light": lambda: None, "heavy": lambda: None}, settings, {"heavy": allocate_50mb}
    )
    assert stats["heavy"].peak_mem_mb > 40
    assert stats["light"].peak_mem_mb < 40
    none = time_interleaved({"x": lambda: None}, TimingSettings(memory_calls=0, min_time_s=0.0))
    assert math.isnan(none["x"].peak_mem_mb) and none["x"].mem_method == "none"


def test_vmhwm_works_here():
    assert timing.memory_method() == "vmhwm"


@pytest.mark.parametrize("method", ["vmhwm", "tracemalloc"])
def test_peak_memory_of_a_50mb_call(monkeypatch, method):
    if method == "vmhwm" and timing.memory_method() != "vmhwm":
        pytest.skip("/proc/self/clear_refs is not writable here")
    monkeypatch.setattr(timing, "memory_method", lambda: method)
    mb, used = peak_memory_mb(allocate_50mb)
    assert used == method
    assert 45 < mb < 100
    small, _ = peak_memory_mb(lambda: None)
    assert small < 5


def test_thread_limit_sets_and_restores():
    def blas_threads():
        return [p["num_threads"] for p in threadpool_info()]

    torch_before, blas_before = torch.get_num_threads(), blas_threads()
    with thread_limit(1):
        assert torch.get_num_threads() == 1
        assert all(n == 1 for n in blas_threads())
    assert torch.get_num_threads() == torch_before
    assert blas_threads() == blas_before
    with pytest.raises(KeyError), thread_limit(1):
        raise KeyError("restored on errors too")
    assert torch.get_num_threads() == torch_before
    with pytest.raises(ValueError), thread_limit(0):
        pass


def test_torch_call_runs_in_inference_mode():
    module = torch.nn.Linear(3, 2).train()
    call = torch_call(module, (torch.ones(1, 3),))
    out = call()
    assert not module.training
    assert out.shape == (1, 2) and out.is_inference()
