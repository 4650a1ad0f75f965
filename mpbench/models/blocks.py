"""Attention blocks shared by the paper's models and the VectorNet-style baseline.

Attention is written with plain matmuls (`torch.matmul`, `softmax`), never
`nn.MultiheadAttention`: no fused fast path that switches on in eval mode, no hidden projections,
and exactly the ops the FLOP counters see. Padding is handled with boolean key masks (True for a
real key): a masked score is replaced by `NEG` (finite, so a row can never turn into NaN), which
`softmax` maps to an exact 0, so a padded key changes nothing. No Python control flow depends on
tensor values and every shape follows the inputs, so the modules trace and export with a dynamic
number of agents.

Set Transformer blocks (Lee et al. 2019, "Set Transformer"), as in its public code: `MAB(X, Y) =
H + relu(fc_o(H))` with `H = fc_q(X) + Attention(fc_q(X), fc_k(Y), fc_v(Y))` (residuals on the
projected queries), layer norms optional and off by default (the paper: "neither positional
encoding nor layer normalization"). One deviation from that code: scores are scaled by
1/sqrt(d_head), the standard scaled dot product, not by 1/sqrt(d_model).
"""

from __future__ import annotations

import contextvars
import math
from contextlib import contextmanager

import torch
from torch import Tensor, nn

#: Score given to masked keys: far below any real score, but finite (no NaN, ONNX-friendly).
NEG = -1e9


def attention(q: Tensor, k: Tensor, v: Tensor, key_mask: Tensor | None = None) -> Tensor:
    """Scaled dot-product attention over heads: q (B, H, Q, d), k and v (B, H, N, d), key_mask
    (B, N) bool (True = a real key) -> (B, H, Q, d)."""
    scores = torch.matmul(q, k.transpose(-1, -2)) * (1.0 / math.sqrt(q.shape[-1]))
    if key_mask is not None:
        scores = scores.masked_fill(~key_mask[:, None, None, :], NEG)
    return torch.matmul(torch.softmax(scores, dim=-1), v)


_SKIP_PADDING = contextvars.ContextVar("skip_padding", default=False)


@contextmanager
def skipping_padding():
    """Within it, modules skip a batch's padding in eval mode too (`skips_padding`), as
    `mpbench train`'s validation does: the same values for less work. Outside it, eval mode
    keeps the graph without data-dependent shapes that export, compilation and counting see."""
    token = _SKIP_PADDING.set(True)
    try:
        yield
    finally:
        _SKIP_PADDING.reset(token)


def skips_padding(module: nn.Module) -> bool:
    """Whether `module` may compute its real rows (agents, polylines, vectors) only: in training,
    or within `skipping_padding`. A graph being compiled in eval mode never does (it keeps the
    static graph, and dynamo cannot trace `ContextVar.get`: each call was a graph break)."""
    if module.training:
        return True
    return not torch.compiler.is_compiling() and _SKIP_PADDING.get()


def per_real_row(fn, rows: tuple[Tensor, ...], mask: Tensor, skip: bool) -> Tensor:
    """`fn(*rows)` for tensors whose first axis N is a row each (agents, polylines) and whose
    rows are independent of one another, computed on the rows with mask (N,) True only when
    `skip` (`skips_padding`: a training batch is mostly padding, on the synthetic world 60-70 %
    of the agents and half the polylines); padded rows then come out zero. Otherwise every row
    goes through `fn`: the graph that is exported, compiled and counted has no data-dependent
    shape, and on one scene (no padding) it does the same work. Padded rows are masked
    downstream either way."""
    if not skip:
        return fn(*rows)
    real = mask.nonzero().squeeze(1)
    out = fn(*(r.index_select(0, real) for r in rows))
    return out.new_zeros(mask.shape[0], *out.shape[1:]).index_copy(0, real, out)


def split_heads(x: Tensor, heads: int) -> Tensor:
    """(B, N, D) -> (B, H, N, D / H)."""
    return x.unflatten(-1, (heads, -1)).transpose(1, 2)


def merge_heads(x: Tensor) -> Tensor:
    """(B, H, N, d) -> (B, N, H d)."""
    return x.transpose(1, 2).flatten(-2)


class MultiHeadAttention(nn.Module):
    """Multi-head attention with query, key, value and output projections (Vaswani et al.):
    queries (B, Q, dim_q) attend to keys/values (B, N, dim_kv) -> (B, Q, dim)."""

    def __init__(self, dim_q: int, dim_kv: int, dim: int, heads: int):
        super().__init__()
        if dim % heads:
            raise ValueError(f"attention width {dim} is not a multiple of {heads} heads")
        self.heads = heads
        self.q = nn.Linear(dim_q, dim)
        self.k, self.v = nn.Linear(dim_kv, dim), nn.Linear(dim_kv, dim)
        self.o = nn.Linear(dim, dim)

    def forward(self, xq: Tensor, xkv: Tensor, key_mask: Tensor | None = None) -> Tensor:
        h = self.heads
        out = attention(
            split_heads(self.q(xq), h),
            split_heads(self.k(xkv), h),
            split_heads(self.v(xkv), h),
            key_mask,
        )
        return self.o(merge_heads(out))


class MAB(nn.Module):
    """Multihead attention block: queries (B, Q, dim_q) attend to (B, N, dim_k) -> (B, Q, dim)."""

    def __init__(self, dim_q: int, dim_k: int, dim: int, heads: int, ln: bool = False):
        super().__init__()
        if dim % heads:
            raise ValueError(f"attention width {dim} is not a multiple of {heads} heads")
        self.heads = heads
        self.fc_q, self.fc_k, self.fc_v = (
            nn.Linear(dim_q, dim),
            nn.Linear(dim_k, dim),
            nn.Linear(dim_k, dim),
        )
        self.fc_o = nn.Linear(dim, dim)
        self.ln0 = nn.LayerNorm(dim) if ln else nn.Identity()
        self.ln1 = nn.LayerNorm(dim) if ln else nn.Identity()

    def forward(self, x: Tensor, y: Tensor, key_mask: Tensor | None = None) -> Tensor:
        h = self.heads
        q = self.fc_q(x)
        a = attention(
            split_heads(q, h), split_heads(self.fc_k(y), h), split_heads(self.fc_v(y), h), key_mask
        )
        o = self.ln0(q + merge_heads(a))
        return self.ln1(o + torch.relu(self.fc_o(o)))


class SAB(nn.Module):
    """Set attention block: MAB(X, X), O(N^2)."""

    def __init__(self, dim_in: int, dim: int, heads: int, ln: bool = False):
        super().__init__()
        self.mab = MAB(dim_in, dim_in, dim, heads, ln)

    def forward(self, x: Tensor, mask: Tensor | None = None) -> Tensor:
        return self.mab(x, x, mask)


class ISAB(nn.Module):
    """Induced set attention block: m inducing points attend to the set, the set attends to them;
    O(N m). Padded elements (mask False) are never attended to; their own outputs are garbage
    that later blocks mask out."""

    def __init__(self, dim_in: int, dim: int, heads: int, inducing: int, ln: bool = False):
        super().__init__()
        self.inducing = nn.Parameter(torch.empty(1, inducing, dim))
        nn.init.xavier_uniform_(self.inducing)
        self.mab0 = MAB(dim, dim_in, dim, heads, ln)
        self.mab1 = MAB(dim_in, dim, dim, heads, ln)

    def forward(self, x: Tensor, mask: Tensor | None = None) -> Tensor:
        h = self.mab0(self.inducing.expand(x.shape[0], -1, -1), x, mask)
        return self.mab1(x, h)


class PMA(nn.Module):
    """Pooling by multihead attention: k learnable seeds attend to the set -> (B, k, dim).
    `offset` (B, 1 or k, dim), when given, is added to the seeds (a conditioned query)."""

    def __init__(self, dim: int, heads: int, seeds: int, ln: bool = False):
        super().__init__()
        self.seeds = nn.Parameter(torch.empty(1, seeds, dim))
        nn.init.xavier_uniform_(self.seeds)
        self.mab = MAB(dim, dim, dim, heads, ln)

    def forward(self, x: Tensor, mask: Tensor | None = None, offset: Tensor | None = None):
        q = self.seeds.expand(x.shape[0], -1, -1)
        return self.mab(q if offset is None else q + offset, x, mask)
