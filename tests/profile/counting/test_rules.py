"""Each counting rule against a hand count on small modules built here, through both the fvcore
and the torch counter; names, free ops, and ops with no rule."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from torch import nn

from mpbench.core.errors import MpbenchError
from mpbench.profile.counting import (
    COUNTERS,
    MacCount,
    classify_op,
    count_macs,
    counter_names,
    register_counter,
)
from mpbench.profile.counting import count as count_module
from mpbench.profile.counting.fvcore_count import fvcore_count
from mpbench.profile.counting.rules import (
    RULES,
    einsum_macs,
    matmul_macs,
    normalise_op_name,
    register_rule,
)
from mpbench.profile.counting.torch_count import torch_count
from tests.profile.counting.helpers import Wrapped

torch.manual_seed(0)
B, T, D, H = 3, 5, 4, 8  # batch, steps, input and hidden widths of the recurrent cases


class Attend(nn.Module):
    def forward(self, q, k, v):
        return F.scaled_dot_product_attention(q, k, v)


class Spectrum(nn.Module):
    """A Linear, then an FFT: an op no rule covers."""

    def __init__(self):
        super().__init__()
        self.lin = nn.Linear(8, 8)

    def forward(self, x):
        return torch.fft.fft(self.lin(x)).real


def _mha_macs(n_q: int, n_k: int, e: int, batch: int) -> int:
    projections = batch * (2 * n_q * e * e + 2 * n_k * e * e)
    return projections + batch * 2 * n_q * n_k * e


x_seq = torch.randn(B, T, D)
x_att = torch.randn(2, 5, 16)
CASES = {
    "linear": (nn.Linear(7, 5), (torch.randn(3, 4, 7),), 3 * 4 * 7 * 5),
    "lstm": (nn.LSTM(D, H, batch_first=True), (x_seq,), T * B * 4 * H * (D + H)),
    "lstm 2 layers bidirectional": (
        nn.LSTM(D, H, num_layers=2, bidirectional=True, batch_first=True),
        (x_seq,),
        2 * T * B * 4 * H * (D + H) + 2 * T * B * 4 * H * (2 * H + H),
    ),
    "lstm projected": (
        nn.LSTM(D, H, proj_size=3, batch_first=True),
        (x_seq,),
        T * B * (4 * H * (D + 3) + 3 * H),
    ),
    "gru": (nn.GRU(D, H, batch_first=True), (x_seq,), T * B * 3 * H * (D + H)),
    "rnn": (nn.RNN(D, H), (x_seq,), T * B * H * (D + H)),
    "lstm cell": (nn.LSTMCell(D, H), (torch.randn(B, D),), B * 4 * H * (D + H)),
    "gru cell": (nn.GRUCell(D, H), (torch.randn(B, D),), B * 3 * H * (D + H)),
    "self-attention (fast path)": (
        nn.MultiheadAttention(16, 4, batch_first=True),
        (x_att, x_att, x_att),
        _mha_macs(5, 5, 16, 2),
    ),
    "cross-attention": (
        nn.MultiheadAttention(16, 4, batch_first=True),
        (x_att, torch.randn(2, 7, 16), torch.randn(2, 7, 16)),
        _mha_macs(5, 7, 16, 2),
    ),
    "sdpa": (
        Attend(),
        (torch.randn(2, 4, 5, 8), torch.randn(2, 4, 7, 8), torch.randn(2, 4, 7, 8)),
        2 * 4 * 5 * 7 * (8 + 8),
    ),
    "sdpa, value width apart": (
        Attend(),
        (torch.randn(2, 4, 5, 8), torch.randn(2, 4, 7, 8), torch.randn(2, 4, 7, 6)),
        2 * 4 * 5 * 7 * (8 + 6),
    ),
}


@pytest.mark.parametrize("counter", ["fvcore", "torch"])
@pytest.mark.parametrize("case", list(CASES))
def test_rule_matches_the_hand_count(case, counter):
    net, inputs, want = CASES[case]
    c = count_macs(Wrapped(net, inputs), 1, counter)
    assert c.macs == want, c.by_op
    assert c.unsupported == {} and c.coverage == 1.0
    assert c.by_module[""] == want


def test_the_fast_attention_path_is_what_torch_counts():
    net, inputs, want = CASES["self-attention (fast path)"]
    c = count_macs(Wrapped(net, inputs), 1, "torch")
    assert c.by_op == {"aten::_native_multi_head_attention": want}
    raw = count_macs(Wrapped(net, inputs), 1, "torch-raw")
    assert raw.macs == 0 and raw.unsupported == {"aten::_native_multi_head_attention": 1}
    assert raw.unsupported_macs["aten::_native_multi_head_attention"] == want
    assert raw.coverage == 0.0


def test_nn_lstm_is_one_mkldnn_call_per_layer_and_direction():
    net, inputs, want = CASES["lstm 2 layers bidirectional"]
    raw = count_macs(Wrapped(net, inputs), 1, "torch-raw")
    assert raw.unsupported == {"aten::mkldnn_rnn_layer": 4}
    assert raw.unsupported_macs == {"aten::mkldnn_rnn_layer": want}


@pytest.mark.parametrize("count", [fvcore_count, torch_count], ids=["fvcore", "torch"])
def test_attention_in_train_mode(count):
    net = nn.MultiheadAttention(16, 4, batch_first=True, dropout=0.0).train()
    c = count(net, (x_att, x_att, x_att), 1, "mha")
    assert c.macs == _mha_macs(5, 5, 16, 2) and c.coverage == 1.0
    assert "aten::_native_multi_head_attention" not in c.by_op


@pytest.mark.parametrize("counter", ["fvcore", "fvcore-raw", "torch", "torch-raw", "thop"])
def test_an_op_without_a_rule_is_unsupported_not_zero(counter):
    c = count_macs(Wrapped(Spectrum(), (torch.randn(4, 8),)), 1, counter)
    fft = [op for op in c.unsupported if "fft" in op]
    assert fft and c.unsupported[fft[0]] == 1
    assert fft[0] not in c.unsupported_macs
    assert c.coverage is None
    assert c.macs == 4 * 8 * 8


def test_free_ops_are_listed_apart():
    net = nn.Sequential(nn.Linear(4, 4), nn.LayerNorm(4), nn.ReLU(), nn.Softmax(-1))
    for counter in ("fvcore", "torch"):
        c = count_macs(Wrapped(net, (torch.randn(2, 4),)), 1, counter)
        assert c.macs == 2 * 4 * 4 and not c.unsupported
        assert any("layer_norm" in op for op in c.free)
        assert any("softmax" in op for op in c.free)
    raw = count_macs(Wrapped(net, (torch.randn(2, 4),)), 1, "fvcore-raw")
    assert raw.by_op["aten::layer_norm"] > 0  # fvcore's default counts the norm


def test_formulas():
    assert matmul_macs((2, 3, 4), (4, 5)) == 2 * 3 * 4 * 5
    assert matmul_macs((7, 1, 3, 4), (6, 4, 5)) == 7 * 6 * 3 * 4 * 5
    assert matmul_macs((4,), (4, 5)) == 4 * 5
    assert matmul_macs((4,), (4,)) == 4
    assert einsum_macs("bij,bjk->bik", [(2, 3, 4), (2, 4, 5)]) == 2 * 3 * 4 * 5
    assert einsum_macs("...ij,...jk", [(7, 2, 3, 4), (2, 4, 5)]) == 7 * 2 * 3 * 4 * 5
    assert einsum_macs("ij,jk,kl->il", [(2, 3), (3, 4), (4, 5)]) == 2 * 3 * 4 + 2 * 4 * 5
    assert einsum_macs("ii->i", [(3, 3)]) == 0


def test_einsum_and_conv_through_both_counters():
    class Mix(nn.Module):
        def __init__(self):
            super().__init__()
            self.conv = nn.Conv1d(3, 6, 5, padding=2)

        def forward(self, x, w):
            return torch.einsum("bcl,cd->bdl", self.conv(x), w)

    inputs = (torch.randn(2, 3, 10), torch.randn(6, 4))
    want = 2 * 6 * 10 * 3 * 5 + 2 * 6 * 10 * 4
    for counter in ("fvcore", "torch"):
        assert count_macs(Wrapped(Mix(), inputs), 1, counter).macs == want


def test_names_and_classes():
    assert normalise_op_name("aten.mkldnn_rnn_layer.default") == "aten::mkldnn_rnn_layer"
    assert normalise_op_name(torch.ops.aten.mm) == "aten::mm"
    assert normalise_op_name("aten::lstm") == "aten::lstm"
    assert normalise_op_name("linear") == "aten::linear"
    assert classify_op("aten::lstm") == "counted"
    assert classify_op("aten::sigmoid_") == classify_op("aten.cumsum") == "free"
    assert classify_op("aten::amax") == classify_op("aten::native_layer_norm") == "free"
    assert classify_op("aten::fft_fft") == classify_op("mylib::add") == "unsupported"
    assert classify_op("aten::mm", counted={"aten::bmm"}) == "unsupported"
    with pytest.raises(ValueError, match="two counting rules"):
        register_rule("aten::mm")(lambda args, outs: 0)
    assert all(op == normalise_op_name(op) for op in RULES)


def test_count_result_and_errors():
    c = MacCount("x", 1, 10, unsupported={"a": 1, "b": 2}, unsupported_macs={"a": 30})
    assert c.flops == 20 and c.coverage is None
    c2 = MacCount("x", 1, 10, unsupported={"a": 1}, unsupported_macs={"a": 30})
    assert c2.coverage == pytest.approx(0.25)
    assert c2.to_json()["flops"] == 20 and c2.to_json()["coverage"] == pytest.approx(0.25)
    assert MacCount("x", 1, 0).coverage == 1.0
    w = Wrapped(nn.Linear(2, 2), (torch.randn(1, 2),))
    with pytest.raises(MpbenchError, match="unknown counter"):
        count_macs(w, 1, "ptflops")
    with pytest.raises(MpbenchError, match="no analytic"):
        count_macs(w, 1, "analytic")
    with pytest.raises(MpbenchError, match="not a torch model"):
        count_macs(object(), 1, "fvcore")
    assert COUNTERS == ("fvcore", "fvcore-raw", "torch", "torch-raw", "thop", "analytic")


def test_a_counter_registers_by_name(monkeypatch):
    monkeypatch.setattr(count_module, "COUNTER_TABLE", dict(count_module.COUNTER_TABLE))
    seen = []

    @register_counter("shapes", scale=3)
    def shapes(module, inputs, n_agents, model, scale=1):
        seen.append((type(module).__name__, module.training, n_agents, model))
        return MacCount("shapes", n_agents, scale * sum(x.numel() for x in inputs), model=model)

    net = nn.Linear(2, 2).train()
    c = count_macs(Wrapped(net, (torch.randn(4, 2),), name="mine"), 5, "shapes")
    assert (c.macs, c.model) == (24, "mine")
    assert seen == [("Linear", False, 5, "mine")] and net.training  # on a prepared copy
    assert counter_names() == (*COUNTERS, "shapes")
    with pytest.raises(ValueError, match="two counters named 'shapes'"):
        register_counter("shapes")(shapes)
