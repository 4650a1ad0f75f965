"""The synthetic world's CPU-independent functions equal the C library's, element by element."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpbench.data.synthetic import libm


@pytest.mark.parametrize(
    ("ours", "reference", "nargs"),
    [
        (libm.exp, math.exp, 1),
        (libm.tan, math.tan, 1),
        (libm.arctan2, math.atan2, 2),
        (libm.power, math.pow, 2),
    ],
)
def test_each_function_is_the_c_librarys(ours, reference, nargs):
    args = np.random.default_rng(0).uniform(-5, 5, (nargs, 2000))
    if ours is libm.power:
        args[0] = np.abs(args[0])
    got = ours(*args)
    assert got.dtype == np.float64 and got.shape == (2000,)
    assert got.tolist() == [reference(*a) for a in args.T]  # bit for bit
    assert isinstance(ours(*args[:, 0]), np.float64)  # scalars stay numpy floats


def test_edges_are_numpys_not_exceptions():
    assert libm.exp(1000.0) == np.inf and libm.exp(-1000.0) == 0.0
    assert np.isnan(libm.tan(np.inf)) and np.isnan(libm.exp(np.nan))
