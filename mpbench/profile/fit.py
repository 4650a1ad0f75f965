"""Least-squares fits of latency: a quadratic in the agent count, and a line in the FLOP count.

Both are weighted by 1 / latency, i.e. they minimise the sum of squared *relative* residuals
((fit - y) / y)^2: latencies span decades (0.1 ms at 1 agent to 100 ms at 512), and unweighted
least squares would fit the largest points alone and leave the small ones, where the constant
overhead lives, tens of percent off. `r2` is the coefficient of determination of that weighted
problem (1 - weighted residual sum / weighted sum about the weighted mean), `rel_rms` the root
mean square relative residual.

Coefficients are not constrained: a fitted term that comes out negative (a quadratic term
absorbed by noise, say) is kept as it is, flagged by `nonnegative`, and left for `r2` and the
reader to judge, rather than clipped to zero, which would silently change the other terms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class WeightedFit:
    """Coefficients of a 1 / y weighted least-squares fit, and how well it fits."""

    coef: tuple[float, ...]
    r2: float
    rel_rms: float  #: root mean square of (fit - y) / y
    n_points: int


def weighted_lstsq(design: np.ndarray, y: np.ndarray) -> WeightedFit:
    """Solve design @ coef ~ y minimising sum(((design @ coef - y) / y)^2); y > 0."""
    x, y = np.asarray(design, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if x.ndim != 2 or y.ndim != 1 or len(x) != len(y):
        raise ValueError(f"design {x.shape} and y {y.shape} do not match")
    if len(y) < x.shape[1]:
        raise ValueError(f"{len(y)} points cannot fit {x.shape[1]} coefficients")
    if not np.all(np.isfinite(y)) or np.any(y <= 0):
        raise ValueError("latencies must be finite and positive")
    w = 1.0 / y
    coef, *_ = np.linalg.lstsq(x * w[:, None], y * w, rcond=None)
    rel = (x @ coef - y) * w
    mean = np.sum(y * w**2) / np.sum(w**2)  # the best constant under the same weights
    ss_tot = np.sum(((y - mean) * w) ** 2)
    ss_res = np.sum(rel**2)
    r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else float(ss_res == 0)
    return WeightedFit(
        tuple(float(c) for c in coef), float(r2), float(np.sqrt(np.mean(rel**2))), len(y)
    )


@dataclass(frozen=True)
class PolyFit:
    """latency_ms ~ c0 + c1 N + c2 N^2 for N agents."""

    c0: float  #: ms
    c1: float  #: ms per agent
    c2: float  #: ms per agent^2
    r2: float
    rel_rms: float
    n_points: int

    @property
    def nonnegative(self) -> bool:
        return min(self.c0, self.c1, self.c2) >= 0

    def predict_ms(self, n_agents) -> np.ndarray:
        n = np.asarray(n_agents, dtype=np.float64)
        return self.c0 + self.c1 * n + self.c2 * n**2


@dataclass(frozen=True)
class FlopFit:
    """latency_ms ~ overhead_ms + ms_per_gflop * GFLOPs; `gflops_per_s` is its inverse slope,
    the effective throughput the model's FLOPs run at beyond the overhead."""

    overhead_ms: float
    ms_per_gflop: float
    r2: float
    rel_rms: float
    n_points: int

    @property
    def gflops_per_s(self) -> float:
        """GFLOP/s; inf for a zero slope, negative if the fitted slope is."""
        return 1e3 / self.ms_per_gflop if self.ms_per_gflop else float("inf")

    @property
    def nonnegative(self) -> bool:
        return min(self.overhead_ms, self.ms_per_gflop) >= 0

    def predict_ms(self, flops) -> np.ndarray:
        return self.overhead_ms + self.ms_per_gflop * np.asarray(flops, dtype=np.float64) * 1e-9


def fit_quadratic(n_agents, latency_ms) -> PolyFit:
    """Fit latency (ms) against the agent count N with 1, N, N^2 (module docstring)."""
    n = np.asarray(n_agents, dtype=np.float64)
    f = weighted_lstsq(np.stack([np.ones_like(n), n, n**2], axis=1), latency_ms)
    return PolyFit(*f.coef, r2=f.r2, rel_rms=f.rel_rms, n_points=f.n_points)


def fit_flops(flops, latency_ms) -> FlopFit:
    """Fit latency (ms) against FLOPs with an overhead and a time per GFLOP (module docstring)."""
    g = np.asarray(flops, dtype=np.float64) * 1e-9
    f = weighted_lstsq(np.stack([np.ones_like(g), g], axis=1), latency_ms)
    return FlopFit(*f.coef, r2=f.r2, rel_rms=f.rel_rms, n_points=f.n_points)
