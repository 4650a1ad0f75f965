"""The CUDA paths on a CPU-only machine: `torch.cuda`'s events, synchronisation and memory
counters replaced by fakes, so that a "cuda" device is seen to reach them (and the CPU path
not to)."""

from __future__ import annotations

import pytest
import torch

from mpbench.core.device import place
from mpbench.core.errors import MpbenchError
from mpbench.profile import device_timing
from mpbench.profile.timing import TimingSettings, time_interleaved, torch_call

CUDA = torch.device("cuda:0")
SETTINGS = TimingSettings(
    warmup_calls=1, min_reps=4, max_reps=4, min_time_s=0.0, rounds=2, memory_calls=1
)


class FakeCuda:
    """A device clock (ms) and allocator the fake kernels advance, and a log of the calls."""

    def __init__(self, monkeypatch):
        self.ms, self.allocated, self.peak, self.log = 0.0, 1000, 1000, []
        fake = self

        class Event:
            def __init__(self, enable_timing=False):
                assert enable_timing
                self.at = None

            def record(self):
                fake.log.append("record")
                self.at = fake.ms

            def synchronize(self):
                fake.log.append("wait")

            def elapsed_time(self, end):
                return end.at - self.at

        monkeypatch.setattr(torch.cuda, "Event", Event)
        monkeypatch.setattr(torch.cuda, "synchronize", lambda d=None: self.log.append(("sync", d)))
        monkeypatch.setattr(torch.cuda, "reset_peak_memory_stats", self.reset)
        monkeypatch.setattr(torch.cuda, "memory_allocated", lambda d=None: self.allocated)
        monkeypatch.setattr(torch.cuda, "max_memory_allocated", lambda d=None: self.peak)

    def reset(self, device=None):
        self.log.append("reset")
        self.peak = self.allocated

    def kernel(self, ms: float, bytes_: int = 0):
        """A call that keeps the device busy `ms` and holds `bytes_` at its peak."""

        def call():
            self.log.append("call")
            self.ms += ms
            self.peak = max(self.peak, self.allocated + bytes_)

        return call


def test_cuda_timing_uses_events_after_a_synchronise(monkeypatch):
    cuda = FakeCuda(monkeypatch)
    mib = 1024 * 1024
    stats = time_interleaved({"k": cuda.kernel(2.0, 3 * mib)}, SETTINGS, device=CUDA)["k"]
    assert stats.p50_ms == pytest.approx(2.0) and stats.spread == 0.0
    assert (stats.mem_method, stats.peak_mem_mb) == ("cuda", pytest.approx(3.0))
    timed = cuda.log[: 5 * (1 + 4)]  # 1 warm-up + 4 timed calls, 5 entries each
    for i in range(0, len(timed), 5):
        assert timed[i : i + 5] == [("sync", CUDA), "record", "call", "record", "wait"]
    assert cuda.log[-4:] == [("sync", CUDA), "reset", "call", ("sync", CUDA)]


def test_the_cpu_path_never_touches_cuda(monkeypatch):
    cuda = FakeCuda(monkeypatch)
    stats = time_interleaved({"k": lambda: None}, SETTINGS, device=torch.device("cpu"))
    assert cuda.log == [] and stats["k"].mem_method in ("vmhwm", "tracemalloc")


def test_cuda_peak_is_what_one_call_adds(monkeypatch):
    cuda = FakeCuda(monkeypatch)
    cuda.allocated = 10 * 1024 * 1024  # resident before the call: not counted
    mb, method = device_timing.cuda_peak_memory_mb(cuda.kernel(1.0, 1024 * 1024), CUDA)
    assert (mb, method) == (pytest.approx(1.0), "cuda")


class Movable:
    """A module or tensor stand-in that records where it was moved."""

    def __init__(self):
        self.moved_to = []

    def to(self, device):
        self.moved_to.append(device)
        return self

    def eval(self):
        return self

    def __call__(self, *inputs):
        return inputs


def test_torch_call_moves_module_and_inputs_to_cuda_once():
    module, x = Movable(), Movable()
    call = torch_call(module, (x,), CUDA)
    assert call() == (x,) and call() == (x,)
    assert module.moved_to == [CUDA] and x.moved_to == [CUDA]
    cpu_module, cpu_x = Movable(), Movable()
    torch_call(cpu_module, (cpu_x,))()
    assert cpu_module.moved_to == [] and cpu_x.moved_to == []  # the CPU path as before


def test_place_moves_torch_models_and_refuses_numpy_ones_on_cuda():
    model = Movable()
    assert place(model, torch.device("cpu"), "m") is model and model.moved_to == []
    assert place(model, CUDA, "m") is model and model.moved_to == [CUDA]
    with pytest.raises(MpbenchError, match=r"^--device cuda:0: model cv has no torch module"):
        place(object(), CUDA, "cv")
