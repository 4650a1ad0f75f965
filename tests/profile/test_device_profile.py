"""`mpbench profile --device`'s latency section: one row per agent count, from the timings."""

from __future__ import annotations

import pytest
import torch

from mpbench.core.errors import MpbenchError
from mpbench.profile.device_profile import device_latency_text
from mpbench.profile.timing import thread_limit


def test_latency_section_has_a_row_per_agent_count():
    with thread_limit(1):
        text = device_latency_text("set_transformer", [1, 4], torch.device("cpu"))
    lines = text.strip().splitlines()
    assert lines[0] == "Latency of the module on cpu (torch eager, quick)"
    assert lines[1].split()[:3] == ["N", "p50", "(ms)"]
    rows = [ln.split() for ln in lines[3:]]
    assert [r[0] for r in rows] == ["1", "4"]
    assert all(float(r[1]) > 0 and float(r[2]) >= float(r[1]) for r in rows)  # p90 >= p50


def test_a_numpy_model_has_nothing_to_time():
    with pytest.raises(MpbenchError, match="constant_velocity has no torch module"):
        device_latency_text("constant_velocity", [1], torch.device("cpu"))
