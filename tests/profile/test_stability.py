"""Stability: spread and drift of known samples, and when a cell counts as unstable."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpbench.profile.stability import drift, is_unstable, spread


def test_spread_is_iqr_over_median():
    assert spread(np.arange(1.0, 6.0)) == pytest.approx((4 - 2) / 3)
    assert spread(np.full(10, 2.0)) == 0.0
    assert math.isnan(spread(np.zeros(4)))


def test_drift_is_the_range_of_round_medians_over_the_median():
    s = np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 4.0, 4.0, 4.0])
    assert drift(s, 3) == pytest.approx((4 - 1) / 2)
    assert drift(np.ones(6), 3) == 0.0
    assert math.isnan(drift(s, 1))  # one round: no drift to see


def test_unstable_above_either_threshold_and_not_on_nan():
    assert not is_unstable(0.1, 0.1, 0.25, 0.25)
    assert is_unstable(0.3, 0.1, 0.25, 0.25) and is_unstable(0.1, 0.3, 0.25, 0.25)
    assert not is_unstable(0.1, math.nan, 0.25, 0.25)
