"""Latency fits: known coefficients recovered exactly, relative weighting, honest signs."""

from __future__ import annotations

import numpy as np
import pytest

from mpbench.profile.fit import fit_flops, fit_quadratic, weighted_lstsq

AGENTS = np.array([1, 2, 4, 8, 16, 32, 64, 128, 256, 512])


def test_quadratic_recovers_known_coefficients():
    latency = 0.3 + 0.02 * AGENTS + 4e-4 * AGENTS**2
    f = fit_quadratic(AGENTS, latency)
    assert f.c0 == pytest.approx(0.3, rel=1e-9)
    assert f.c1 == pytest.approx(0.02, rel=1e-9)
    assert f.c2 == pytest.approx(4e-4, rel=1e-9)
    assert f.r2 == pytest.approx(1.0, abs=1e-12)
    assert f.rel_rms < 1e-12
    assert f.nonnegative and f.n_points == 10
    assert f.predict_ms(AGENTS) == pytest.approx(latency, rel=1e-9)


def test_flop_fit_recovers_overhead_and_throughput():
    flops = np.geomspace(1e6, 1e10, 9)
    latency = 0.25 + flops / 80e9 * 1e3  # 0.25 ms overhead, 80 GFLOP/s
    f = fit_flops(flops, latency)
    assert f.overhead_ms == pytest.approx(0.25, rel=1e-9)
    assert f.gflops_per_s == pytest.approx(80.0, rel=1e-9)
    assert f.r2 == pytest.approx(1.0, abs=1e-12)
    assert f.predict_ms(flops) == pytest.approx(latency, rel=1e-9)


def test_relative_weighting_keeps_small_latencies_close():
    """A 10 % error at 512 agents must not throw the 1-agent end off, as an unweighted fit
    does."""
    latency = 0.3 + 0.02 * AGENTS + 4e-4 * AGENTS**2
    latency[-1] *= 1.10
    weighted = fit_quadratic(AGENTS, latency).predict_ms(AGENTS[:4])
    plain = np.polyval(np.polyfit(AGENTS, latency, 2), AGENTS[:4])
    rel_weighted = np.abs(weighted / latency[:4] - 1).max()
    rel_plain = np.abs(plain / latency[:4] - 1).max()
    assert rel_weighted < rel_plain


def test_negative_terms_are_kept_not_clipped():
    latency = 1.0 + 0.5 * AGENTS - 5e-4 * AGENTS**2  # concave, positive on the range
    f = fit_quadratic(AGENTS, latency)
    assert f.c2 == pytest.approx(-5e-4, rel=1e-9)
    assert not f.nonnegative


def test_r2_drops_for_a_poor_model():
    rng = np.random.default_rng(0)
    latency = np.exp(rng.normal(0, 1, AGENTS.size))  # no trend at all
    f = fit_quadratic(AGENTS, latency)
    assert f.r2 < 0.9 and f.rel_rms > 0.1


def test_bad_inputs():
    with pytest.raises(ValueError, match="points"):
        fit_quadratic([1, 2], [1.0, 2.0])
    with pytest.raises(ValueError, match="positive"):
        fit_flops([1e6, 2e6, 3e6], [1.0, 0.0, 2.0])
    with pytest.raises(ValueError, match="match"):
        weighted_lstsq(np.ones((3, 2)), np.ones(4))
