"""Every torch model in the registry, counted at both built-in tasks: the counters agree with each
other and with the closed forms, grow with N as the architectures say, and the raw counters show
their gaps."""

from __future__ import annotations

import functools
import warnings

import numpy as np
import pytest

from mpbench.core.contract import TorchPredictor
from mpbench.core.task import AV1
from mpbench.profile.counting import count_macs, paper_method_gflops
from mpbench.profile.counting.analytic import analytic_count
from tests.models.helpers import EACH_TASK
from tests.registry_util import create_for_test, shipped_models


@functools.cache
def model(name: str, task: str = AV1.name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return create_for_test(name, task=task)


TORCH_MODELS = [n for n in shipped_models() if isinstance(model(n), TorchPredictor)]
#: Agent counts of the growth law: five points over the same 1 to 64 (a cubic fit and its check
#: need four and one), three of them those the counters are compared at (counted once).
SWEEP = (1, 4, 10, 16, 64)
#: Models whose multiply-adds do not depend on the agents: they see them only in a raster.
RASTER_ONLY = ("r18_k3_c1_r100", "r18_k3_c1_r400")


@functools.cache
def counted(name: str, n: int, counter: str, task: str = AV1.name):
    return count_macs(model(name, task), n, counter)


def test_every_torch_model_is_covered():
    assert {"lstm_mhsa", "set_transformer", "vectornet"} <= set(TORCH_MODELS)


@EACH_TASK
@pytest.mark.parametrize("n", [1, 10, 64])
@pytest.mark.parametrize("name", TORCH_MODELS)
def test_counters_agree_with_full_coverage(name, n, task):
    fv, th, an = (counted(name, n, c, task.name) for c in ("fvcore", "torch", "analytic"))
    assert an.macs > 0
    for c in (fv, th):
        assert c.macs == pytest.approx(an.macs, rel=0.01), (c.counter, c.by_op, an.by_op)
        assert c.coverage == 1.0 and c.unsupported == {}
        assert c.by_module[""] == c.macs
        assert c.free  # views, activations, softmax... are listed, not hidden
    assert fv.by_module == th.by_module  # one attribution, whichever tracer
    assert fv.flops == 2 * fv.macs


@EACH_TASK
@pytest.mark.parametrize("name", TORCH_MODELS)
def test_growth_with_agents_follows_the_closed_form(name, task):
    """MACs as a polynomial in N: the measured coefficients are the closed form's (linear for
    ISAB and VectorNet's per-target attention, quadratic for full self-attention)."""
    ns = np.array(SWEEP, float)
    measured = np.array([counted(name, n, "torch", task.name).macs for n in SWEEP], float)
    closed = np.array([analytic_count(model(name, task.name), n).macs for n in SWEEP], float)
    np.testing.assert_allclose(measured, closed, rtol=0.01)
    got = np.polynomial.polynomial.polyfit(ns, measured, 3)
    want = np.polynomial.polynomial.polyfit(ns, closed, 3)
    scale = measured.max()
    np.testing.assert_allclose(
        got * ns.max() ** np.arange(4), want * ns.max() ** np.arange(4), atol=1e-6 * scale
    )
    assert abs(want[3]) * ns.max() ** 3 < 1e-6 * scale  # never cubic
    if name in RASTER_ONLY:
        assert np.all(np.diff(measured) == 0)  # agents are drawn into the raster, free
        return
    quadratic = want[2] * ns.max() ** 2 > 1e-6 * scale
    assert quadratic == name.startswith("lstm_mhsa")  # full self-attention over agents
    assert np.all(np.diff(measured) > 0)


def test_fvcore_raw_misses_the_lstm_the_papers_way():
    raw = counted("lstm_mhsa", 10, "fvcore-raw")
    assert raw.unsupported["aten::lstm"] == 1
    assert raw.unsupported_macs["aten::lstm"] > 0
    assert raw.coverage is not None and raw.coverage < 1
    assert raw.by_op["aten::layer_norm"] > 0  # and counts a norm mpbench calls free
    ours = counted("lstm_mhsa", 10, "fvcore")
    assert raw.unsupported_macs["aten::lstm"] == ours.by_op["aten::lstm"]
    assert paper_method_gflops(raw) == pytest.approx(0.5 * raw.macs / 1e9)
    with pytest.raises(ValueError, match="fvcore with its defaults"):
        paper_method_gflops(ours)


def test_torch_raw_misses_the_lstm_on_cpu():
    raw = counted("lstm_mhsa", 10, "torch-raw")
    assert raw.unsupported == {"aten::mkldnn_rnn_layer": 1}
    assert raw.macs + raw.missed_macs == counted("lstm_mhsa", 10, "torch").macs


@pytest.mark.parametrize("name", TORCH_MODELS)
def test_thop_is_shown_raw_with_its_gaps(name):
    c = counted(name, 10, "thop")
    assert c.macs > 0 and c.by_module[""] == c.macs
    assert "Linear" in c.by_op
    if name in RASTER_ONLY:  # modules only (convolutions, a linear head): nothing escapes thop
        assert c.unsupported == {} and c.coverage == 1.0
        return
    gaps = {op: m for op, m in c.unsupported_macs.items() if op.startswith("aten::bmm in ")}
    assert gaps and all(m > 0 for m in gaps.values())  # functional attention matmuls
    assert c.coverage is not None and c.coverage < 1


def test_thop_and_the_others_leave_the_users_module_alone():
    m = model("lstm_mhsa")
    before = {k: v.clone() for k, v in m.module.state_dict().items()}
    for counter in ("thop", "fvcore", "torch"):
        count_macs(m, 4, counter)
    for mod in m.module.modules():
        assert "total_ops" not in mod._buffers and "total_params" not in mod._buffers
    assert not m.module.training
    after = m.module.state_dict()
    assert before.keys() == after.keys() and all(before[k].equal(after[k]) for k in before)
