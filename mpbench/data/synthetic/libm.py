"""exp, tan, arctan2 and power with the same bits on every CPU, for the synthetic world.

numpy computes float64 `exp`, `tan`, `arctan2` and `power` (`x ** 3` too) with AVX-512 kernels
(SVML) where the CPU has them, and with the C library's functions elsewhere; the two differ in
the last bits (on 200,000 random arguments: 9,457, 1,113, 15,566 and 10,532 results). A seeded
world must be the same scenes on every machine (their content digests name them, and committed
results were generated from them), so the world calls these, which apply the C library's `math`
functions element by element: the bits numpy gives on a CPU without AVX-512 (checked on one with
it under NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL"). `sin`, `cos`, `sqrt`, `hypot` and
`x ** 2` are the same on every CPU already (measured alike) and stay numpy's.
"""

from __future__ import annotations

import math

import numpy as np

_EXP_MAX = 709.782712893384  #: above it, exp overflows: inf, as numpy gives (math raises)


def _exp(x: float) -> float:
    return math.inf if x >= _EXP_MAX else math.exp(x)  # NaN stays NaN


def _tan(x: float) -> float:
    return math.tan(x) if math.isfinite(x) else math.nan


_UFUNCS = {
    "exp": np.frompyfunc(_exp, 1, 1),
    "tan": np.frompyfunc(_tan, 1, 1),
    "arctan2": np.frompyfunc(math.atan2, 2, 1),
    "power": np.frompyfunc(math.pow, 2, 1),
}


def _float64(out):
    """A ufunc's object result as float64: an array for arrays, a numpy float for scalars."""
    return np.float64(out) if np.ndim(out) == 0 else np.asarray(out, np.float64)


def exp(x):
    """`np.exp` of float64 `x`, CPU-independent."""
    return _float64(_UFUNCS["exp"](np.asarray(x, np.float64)))


def tan(x):
    """`np.tan` of float64 `x` (radians), CPU-independent."""
    return _float64(_UFUNCS["tan"](np.asarray(x, np.float64)))


def arctan2(y, x):
    """`np.arctan2(y, x)` of float64 arrays (radians), CPU-independent."""
    return _float64(_UFUNCS["arctan2"](np.asarray(y, np.float64), np.asarray(x, np.float64)))


def power(x, e):
    """`np.power(x, e)` of float64 `x` and exponent `e`, CPU-independent."""
    return _float64(_UFUNCS["power"](np.asarray(x, np.float64), np.asarray(e, np.float64)))
