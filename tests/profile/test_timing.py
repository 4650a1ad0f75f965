"""Timing: the stats' arithmetic, the interleaved schedule, peak memory and thread limits. No
assertion on how fast anything runs: these machines are shared and noisy."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch
from threadpoolctl import threadpool_info

from mpbench.profile import timing
from mpbench.profile.timing import (
    QUICK,
    LatencyStats,
    TimingSettings,
    load_average,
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
        warmup_calls=2,
        min_reps=6,
        max_reps=6,
        min_time_s=0.0,
        rounds=3,
        memory_calls=1,
        seed=1,
        remeasure=0,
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


class FakeClock:
    """A clock the timed systems advance: `tick(ms)` is a call that takes `ms`."""

    def __init__(self):
        self.ns = 0

    def __call__(self) -> int:
        return self.ns

    def tick(self, ms: float) -> None:
        self.ns += round(ms * 1e6)


def stepping(clock: FakeClock, durations):
    """A system whose successive calls take `durations` (ms), then the last one forever."""
    it = iter(durations)
    last = [None]

    def call():
        last[0] = next(it, last[0])
        clock.tick(last[0])

    return call


STEADY = TimingSettings(
    warmup_calls=1, min_reps=8, max_reps=8, min_time_s=0.0, rounds=2, memory_calls=0, remeasure=2
)


def test_steady_systems_are_measured_once(monkeypatch):
    clock = FakeClock()
    monkeypatch.setattr(timing, "_clock_ns", clock)
    stats = time_interleaved({"a": stepping(clock, [1.0]), "b": stepping(clock, [2.0])}, STEADY)
    for name, ms in (("a", 1.0), ("b", 2.0)):
        s = stats[name]
        assert (s.p50_ms, s.spread, s.drift) == (pytest.approx(ms), 0.0, 0.0)
        assert (s.attempts, s.unstable, s.reps) == (1, False, 8)


def _counted(systems: dict, calls: dict, log: list) -> dict:
    """`systems` whose calls are counted in `calls` and logged in order in `log`."""

    def counted(n):
        def call():
            calls[n] = calls.get(n, 0) + 1
            log.append(n)
            systems[n]()

        return call

    return {n: counted(n) for n in systems}


#: warm-up 1 call, then each measurement of STEADY is 2 rounds of 4 calls a system
DRIFTING = [1.0] + ([1.0] * 4 + [2.0] * 4) * 3  #: doubles after each first round: drift 2/3
SETTLES = [1.0] + [1.0] * 4 + [3.0] * 4 + [1.0] * 100  #: drifts in its first measurement only


def test_an_unstable_system_has_its_whole_cell_remeasured(monkeypatch):
    """`c` drifts in the first measurement: `a` and `c` are both measured again, together, and
    both keep the second measurement's numbers, the first kept in brief."""
    clock = FakeClock()
    monkeypatch.setattr(timing, "_clock_ns", clock)
    calls, log = {}, []
    systems = {"a": stepping(clock, [1.0]), "c": stepping(clock, SETTLES)}
    stats = time_interleaved(_counted(systems, calls, log), STEADY)
    assert calls == {"a": 1 + 2 * 8, "c": 1 + 2 * 8}
    second = log[2 + 16 :]
    assert sorted(second) == ["a"] * 8 + ["c"] * 8  # interleaved together again
    for name in ("a", "c"):
        s = stats[name]
        assert (s.attempts, s.unstable, len(s.earlier)) == (2, False, 1)
        assert s.p50_ms == pytest.approx(1.0)  # the second measurement's
    assert stats["c"].earlier[0]["unstable"] and stats["c"].earlier[0]["drift"] > 0.25
    assert not stats["a"].earlier[0]["unstable"]
    assert stats["a"].earlier[0]["p50_ms"] == pytest.approx(1.0)


def test_a_drifting_cell_is_measured_up_to_the_limit_then_marked(monkeypatch):
    """`b` drifts in every measurement: the cell is measured 1 + 2 times, every system each
    time; `b` is marked, `a` (steady) not, and both keep every attempt."""
    clock = FakeClock()
    monkeypatch.setattr(timing, "_clock_ns", clock)
    calls, log = {}, []
    systems = {"a": stepping(clock, [1.0]), "b": stepping(clock, DRIFTING)}
    stats = time_interleaved(_counted(systems, calls, log), STEADY)
    assert calls == {"a": 1 + 3 * 8, "b": 1 + 3 * 8}
    assert (stats["a"].attempts, stats["a"].unstable) == (3, False)
    assert (stats["b"].attempts, stats["b"].unstable) == (3, True)
    assert stats["b"].drift == pytest.approx(2 / 3)  # (2 - 1) / median 1.5
    assert [e["unstable"] for e in stats["b"].earlier] == [True, True]
    assert len(stats["a"].earlier) == 2


def test_a_wide_system_is_marked_by_its_spread(monkeypatch):
    clock = FakeClock()
    monkeypatch.setattr(timing, "_clock_ns", clock)
    wide = [1.0] + [1.0, 3.0] * 100  # the same in both rounds: no drift, IQR / median = 1
    settings = replace(STEADY, remeasure=1)
    s = time_interleaved({"w": stepping(clock, wide)}, settings)["w"]
    assert s.drift == 0.0 and s.spread == pytest.approx(1.0)
    assert (s.attempts, s.unstable) == (2, True)
    loose = replace(settings, max_spread=1.5)
    s = time_interleaved({"w": stepping(clock, wide)}, loose)["w"]
    assert (s.attempts, s.unstable) == (1, False)


def test_stability_settings_are_checked():
    with pytest.raises(ValueError):
        TimingSettings(remeasure=-1)
    with pytest.raises(ValueError):
        TimingSettings(max_drift=0.0)
    assert QUICK.remeasure == 0  # quick runs mark, they do not re-measure


def test_old_call_sites_get_the_defaults():
    s = LatencyStats(1, 1.0, 1.0, 1.0, 0.0, 1.0, 1.0, math.nan, "none")
    assert math.isnan(s.spread) and math.isnan(s.drift) and s.attempts == 1 and not s.unstable


def test_load_average_is_three_numbers_or_none(monkeypatch):
    avg = load_average()
    assert avg is None or (len(avg) == 3 and all(x >= 0 for x in avg))

    def refuse():
        raise OSError("no load average here")

    monkeypatch.setattr(timing.os, "getloadavg", refuse)
    assert load_average() is None
