"""The one table of counting rules: op name -> MAC formula, and the ops that are free.

Formulas are small pure functions over shapes (tuples of ints) and scalar arguments. A rule
(`register_rule`) turns an op's positional arguments in *call form* (tensors as shape tuples,
tensor lists as lists of shapes, scalars as they are, None where unknown) and its outputs in
the same form into MACs. The fvcore handles and the FlopCounterMode formulas are adapters from
their libraries' argument forms to this call form (`fvcore_count`, `torch_count`), so both
counters share every formula. Op names are normalised to `namespace::name` ("aten::lstm"; FCM's
`aten.mkldnn_rnn_layer.default` -> "aten::mkldnn_rnn_layer") in every output.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from typing import Any

from mpbench.core.errors import MpbenchError

Shape = tuple[int, ...]
Formula = Callable[[Sequence[Any], Sequence[Any]], int]

# ---------------------------------------------------------------------------------- formulas


def broadcast(a: Sequence[int], b: Sequence[int]) -> Shape:
    """The broadcast of two batch shapes (numpy rules)."""
    n = max(len(a), len(b))
    a, b = (1,) * (n - len(a)) + tuple(a), (1,) * (n - len(b)) + tuple(b)
    return tuple(x if y == 1 else y for x, y in zip(a, b, strict=True))


def matmul_macs(a_shape: Sequence[int], b_shape: Sequence[int]) -> int:
    """`torch.matmul(a, b)` with its 1-D and broadcasting rules: batch x m x k x n."""
    a, b = tuple(a_shape), tuple(b_shape)
    if len(a) == 1 and len(b) == 1:
        return a[0]
    a = (1, *a) if len(a) == 1 else a
    b = (*b, 1) if len(b) == 1 else b
    return math.prod(broadcast(a[:-2], b[:-2])) * a[-2] * a[-1] * b[-1]


def linear_layer_macs(rows: int, n_in: int, n_out: int) -> int:
    """A dense layer applied to `rows` vectors: rows x in x out (the bias is free)."""
    return rows * n_in * n_out


def attention_macs(q_len: int, k_len: int, width: int, v_width: int | None = None, batch=1) -> int:
    """Scores Q K^T and their product with V, over `batch` heads x batch: the query-key width
    summed over heads is `width`, the value width `v_width` (default `width`)."""
    return batch * q_len * k_len * (width + (width if v_width is None else v_width))


def recurrent_layer_macs(
    steps: int, batch: int, input: int, hidden: int, gates: int, directions=1, proj=0
) -> int:
    """Gate matmuls of one recurrent layer: per step and sequence, `gates` x hidden outputs
    from the input and the recurrent state (hidden, or `proj` with a projection), plus the
    projection hidden -> proj."""
    state = proj or hidden
    return directions * steps * batch * (gates * hidden * (input + state) + proj * hidden)


def lstm_layer_macs(steps: int, batch: int, input: int, hidden: int, directions=1, proj=0) -> int:
    """One nn.LSTM layer (4 gates), or `steps` calls of an LSTMCell."""
    return recurrent_layer_macs(steps, batch, input, hidden, 4, directions, proj)


def gru_layer_macs(steps: int, batch: int, input: int, hidden: int, directions=1) -> int:
    """One nn.GRU layer (3 gates), or `steps` calls of a GRUCell."""
    return recurrent_layer_macs(steps, batch, input, hidden, 3, directions)


def rnn_layer_macs(steps: int, batch: int, input: int, hidden: int, directions=1) -> int:
    """One Elman nn.RNN layer (tanh or relu), or `steps` calls of an RNNCell."""
    return recurrent_layer_macs(steps, batch, input, hidden, 1, directions)


def sdpa_macs(q_shape: Sequence[int], k_shape: Sequence[int], v_shape: Sequence[int]) -> int:
    """Scaled dot-product attention q (..., Lq, d), k (..., Lk, d), v (..., Lk, dv); the
    query's batch and head dims (grouped-query heads broadcast), masks and causality ignored."""
    return attention_macs(
        q_shape[-2], k_shape[-2], q_shape[-1], v_shape[-1], math.prod(q_shape[:-2])
    )


def mha_macs(q_shape: Sequence[int], k_shape: Sequence[int], embed_dim: int) -> int:
    """nn.MultiheadAttention's fused kernel: q projection of the queries, k and v of the keys,
    attention over all heads (widths summing to embed_dim), output projection."""
    q_rows, k_rows = math.prod(q_shape[:-1]), math.prod(k_shape[:-1])
    batch = math.prod(q_shape[:-2])
    e = embed_dim
    return (
        linear_layer_macs(q_rows, e, e)
        + 2 * linear_layer_macs(k_rows, e, e)
        + attention_macs(q_shape[-2], k_shape[-2], e, batch=batch)
        + linear_layer_macs(q_rows, e, e)
    )


def conv_macs(
    x_shape: Sequence[int], w_shape: Sequence[int], out_shape: Sequence[int], transposed=False
) -> int:
    """Convolution: every output (input, if transposed) element times the kernel's reach."""
    return math.prod(x_shape if transposed else out_shape) * math.prod(w_shape[1:])


def einsum_macs(equation: str, shapes: Sequence[Sequence[int]]) -> int:
    """einsum contracted left to right, pairwise: each pair costs the product of the sizes of
    all its indices. A single operand (a sum or a permutation) is free."""
    eq = equation.replace(" ", "")
    lhs, arrow, out = eq.partition("->")
    terms = lhs.split(",")
    extra = [len(s) - len(t.replace("...", "")) for t, s in zip(terms, shapes, strict=True)]
    spare = sorted(set("ABCDEFGHIJKLMNOPQRSTUVWXYZ") - set(eq))
    ellipsis = "".join(spare[: max(extra)])
    sizes: dict[str, int] = {}
    for i, (t, s) in enumerate(zip(terms, shapes, strict=True)):
        terms[i] = t.replace("...", ellipsis[len(ellipsis) - extra[i] :])
        for letter, size in zip(terms[i], s, strict=True):
            sizes[letter] = max(sizes.get(letter, 1), size)
    if arrow:
        out = out.replace("...", ellipsis)
    else:
        letters = "".join(terms)
        out = "".join(sorted(c for c in set(letters) if letters.count(c) == 1))
    macs, cur = 0, terms[0]
    for j, nxt in enumerate(terms[1:], start=2):
        keep = set(out).union(*terms[j:])
        both = set(cur) | set(nxt)
        macs += math.prod(sizes[c] for c in both)
        cur = "".join(c for c in both if c in keep)
    return macs


# ---------------------------------------------------------------------------------- the table


@dataclass(frozen=True)
class Rule:
    """The MAC formula of one op, over its call-form arguments and outputs."""

    op: str
    formula: Formula
    what: str

    def macs(self, args: Sequence[Any], outs: Sequence[Any] = ()) -> int:
        try:
            return int(self.formula(args, outs))
        except (TypeError, IndexError, ValueError, StopIteration, ZeroDivisionError) as e:
            raise MpbenchError(f"{self.op}: cannot count its arguments {args}: {e}") from None


RULES: dict[str, Rule] = {}


def register_rule(*ops: str, what: str = "") -> Callable[[Formula], Formula]:
    """Register `formula(args, outs) -> MACs` for ops named `aten::name`."""

    def add(fn: Formula) -> Formula:
        for op in ops:
            if op in RULES:
                raise ValueError(f"two counting rules for {op}")
            RULES[op] = Rule(op, fn, what or (fn.__doc__ or "").strip().splitlines()[0])
        return fn

    return add


@register_rule("aten::mm", "aten::bmm", "aten::matmul", "aten::mv", "aten::dot", "aten::vdot")
def _matmul(args, outs):
    """a @ b"""
    return matmul_macs(args[0], args[1])


@register_rule("aten::addmm", "aten::baddbmm", "aten::addbmm", "aten::addmv")
def _add_matmul(args, outs):
    """bias + a @ b (the bias is free)"""
    return matmul_macs(args[1], args[2])


@register_rule("aten::linear")
def _linear(args, outs):
    """x @ w.T (+ bias)"""
    w = args[1]
    return linear_layer_macs(math.prod(args[0][:-1]), w[-1], w[0] if len(w) == 2 else 1)


@register_rule("aten::einsum")
def _einsum(args, outs):
    """einsum, pairwise left to right"""
    return einsum_macs(args[0], args[1])


@register_rule("aten::_convolution", "aten::convolution")
def _convolution(args, outs):
    """convolution (transposed too)"""
    return conv_macs(args[0], args[1], outs[0], bool(args[6]))


@register_rule("aten::conv1d", "aten::conv2d", "aten::conv3d")
def _conv(args, outs):
    """convolution"""
    return conv_macs(args[0], args[1], outs[0])


_GATES = {"aten::lstm": 4, "aten::gru": 3, "aten::rnn_tanh": 1, "aten::rnn_relu": 1}


def _layers_macs(rows: int, weights: list[Shape], gates: int) -> int:
    """Weight matrices of stacked layers and directions, in nn.RNN order (w_ih, w_hh[, w_hr])."""
    macs, i = 0, 0
    while i + 1 < len(weights):
        w_ih, w_hh = weights[i], weights[i + 1]
        hidden = w_ih[0] // gates
        proj = w_hh[1] if w_hh[1] != hidden else 0
        macs += recurrent_layer_macs(rows, 1, w_ih[1], hidden, gates, proj=proj)
        i += 3 if proj else 2
    return macs


def _recurrent(gates: int) -> Formula:
    def formula(args, outs):
        """all layers and directions of a recurrent module"""
        params = next(a for a in args[1:] if isinstance(a, list) and any(len(s) == 2 for s in a))
        weights = [tuple(s) for s in params if len(s) == 2]
        return _layers_macs(math.prod(args[0][:-1]), weights, gates)

    return formula


for _op, _g in _GATES.items():
    register_rule(_op, what="gate matmuls of every layer and direction")(_recurrent(_g))


@register_rule("aten::mkldnn_rnn_layer")
def _mkldnn_layer(args, outs):
    """one layer and direction of nn.LSTM on CPU (torch >= 2.1)"""
    w_ih, hidden = args[1], args[10]
    gates = w_ih[0] // hidden
    return recurrent_layer_macs(math.prod(args[0][:-1]), 1, w_ih[1], hidden, gates, proj=0)


@register_rule("aten::lstm_cell", "aten::gru_cell", "aten::rnn_tanh_cell", "aten::rnn_relu_cell")
def _cell(args, outs):
    """one step of a recurrent cell"""
    w_ih, w_hh = args[2], args[3]
    hidden = w_hh[1]
    return recurrent_layer_macs(math.prod(args[0][:-1]), 1, w_ih[1], hidden, w_ih[0] // hidden)


@register_rule(
    "aten::scaled_dot_product_attention",
    "aten::_scaled_dot_product_flash_attention_for_cpu",
    "aten::_scaled_dot_product_flash_attention",
    "aten::_scaled_dot_product_efficient_attention",
    "aten::_scaled_dot_product_cudnn_attention",
    "aten::_scaled_dot_product_attention_math",
    "aten::_scaled_dot_product_fused_attention_overrideable",
)
def _sdpa(args, outs):
    """Q K^T and A V"""
    return sdpa_macs(args[0], args[1], args[2])


@register_rule("aten::_native_multi_head_attention")
def _mha(args, outs):
    """projections, Q K^T, A V and the output projection"""
    return mha_macs(args[0], args[1], args[3])


# ---------------------------------------------------------------------------------- free ops


def _names(text: str) -> list[str]:
    return text.split()


_ELEMENTWISE = _names(
    """add sub rsub mul div neg abs sign exp expm1 log log1p log2 sqrt rsqrt pow square
reciprocal clamp clamp_min clamp_max floor ceil round trunc frac remainder fmod floor_divide
addcmul addcdiv lerp where masked_fill masked_scatter fill zero eq ne lt le gt ge logical_not
logical_and logical_or logical_xor bitwise_not bitwise_and bitwise_or bitwise_xor __and__ __or__
__xor__ __invert__ isnan isinf isfinite nan_to_num minimum maximum"""
)
_ACTIVATIONS = _names(
    """relu relu6 leaky_relu prelu _prelu_kernel elu selu celu gelu silu mish sigmoid
tanh hardtanh hardswish hardsigmoid softplus softsign threshold glu logsigmoid dropout
native_dropout feature_dropout alpha_dropout softmax _softmax _safe_softmax log_softmax
_log_softmax"""
)
_NORMS_REDUCTIONS = _names(
    """layer_norm native_layer_norm batch_norm native_batch_norm
_native_batch_norm_legit _native_batch_norm_legit_no_training group_norm native_group_norm
instance_norm rms_norm _fused_rms_norm linalg_vector_norm norm frobenius_norm sum mean prod var
std var_mean std_mean logsumexp cumsum cumprod amax amin max min aminmax argmax argmin all any
sort argsort topk count_nonzero"""
)
_POOLING = _names(
    """max_pool1d max_pool2d max_pool3d max_pool2d_with_indices max_pool3d_with_indices
avg_pool1d avg_pool2d avg_pool3d adaptive_avg_pool1d adaptive_avg_pool2d adaptive_avg_pool3d
_adaptive_avg_pool2d _adaptive_avg_pool3d adaptive_max_pool1d adaptive_max_pool2d
adaptive_max_pool3d upsample_nearest1d upsample_nearest2d upsample_nearest3d upsample_linear1d
upsample_bilinear2d upsample_bicubic2d upsample_trilinear3d grid_sampler grid_sampler_2d"""
)
_SHAPE = _names(
    """view _unsafe_view reshape t transpose permute expand expand_as squeeze unsqueeze
flatten unflatten contiguous clone slice select narrow split split_with_sizes unsafe_split
unsafe_split_with_sizes chunk unsafe_chunk unbind cat stack repeat tile flip roll
constant_pad_nd pad reflection_pad1d reflection_pad2d replication_pad1d replication_pad2d
as_strided alias detach lift_fresh to _to_copy type_as copy copy_ size numel dim stride Int
Float Bool ScalarImplicit IntImplicit FloatImplicit item _local_scalar_dense scalar_tensor
tensor empty empty_like empty_strided new_empty new_empty_strided new_zeros new_ones new_full
zeros zeros_like ones ones_like full full_like eye arange linspace index index_select index_put
gather scatter scatter_add index_copy masked_select nonzero embedding one_hot device"""
)
_BASE = _ELEMENTWISE + _ACTIVATIONS + _NORMS_REDUCTIONS + _POOLING + _SHAPE
#: Ops free by convention (see the package docstring), by name without namespace, with their
#: in-place variants (`add_`, `sigmoid_`).
FREE_OPS: frozenset[str] = frozenset(_BASE + [f"{n}_" for n in _BASE if not n.endswith("_")])
_FREE_NAMESPACES = ("aten", "prim")


def normalise_op_name(op: Any) -> str:
    """ "aten::lstm" for any form a counter uses: jit kinds ("aten::lstm"), dispatcher packets
    and overloads ("aten.mkldnn_rnn_layer", "aten.mm.default") and fvcore's short keys
    ("linear")."""
    s = str(op)
    if "::" in s:
        ns, name = s.split("::", 1)
        return f"{ns}::{name}" if ns == "prim" else f"{ns}::{name.split('.')[0]}"
    if "." in s:
        ns, name = s.split(".")[:2]
        return f"{ns}::{name}"
    return f"aten::{s}"


def is_free(op: str) -> bool:
    """Free by convention: elementwise, shape, norm, pooling and reduction ops of aten / prim."""
    ns, _, name = normalise_op_name(op).partition("::")
    return ns in _FREE_NAMESPACES and name in FREE_OPS


def classify_op(op: str, counted: Collection[str] | None = None) -> str:
    """ "counted" (a rule, or in `counted`: a counter's own table), "free" or "unsupported"."""
    name = normalise_op_name(op)
    if name in (RULES if counted is None else counted):
        return "counted"
    return "free" if is_free(name) else "unsupported"
