"""The paper's augmentations, on encoded batches in the focal agent's frame.

(i) dropped history points, (ii) random 90-degree rotations, (iii) N(0, 0.2 m) perturbations of
the observed positions; and ours, off by default, (iv) mirror images across the focal agent's
heading (y -> -y). They act on `Batch.inputs` after encoding (the split is encoded once,
with its goal points and map features, and re-augmented every epoch), so the trainer must know
which tensors and channels are what: a `Layout`, which a model gives as `model.augment_layout`
(or the trainer derives from `mpbench.models.features`, see `layout_of`).

- `Tracks`: agents' observed tracks, channels last, (B, A, T, C) by default. `xy` names the
  channels that start an (x, y) position pair, `vectors` those that start a direction pair
  (displacements, velocities), `flags` the validity channels (1 valid, 0 not); `mask` the index
  of a separate bool (B, A, T) validity input, `agent_mask` of a bool (B, A) one. The focal
  agent is agent `focal` (index along the agent axis).
- `Points`: points and vectors with no validity of their own (goal points, map polylines):
  only turned and mirrored.

Rotation by k * 90 degrees turns every xy and vector pair of every input and the target alike:
exact (swaps and sign changes), so four quarter turns are the identity bit for bit. A mirror
negates the y of every such pair (before any turn): the focal agent still drives along +x, so
unlike a turn it keeps the scene one the model meets at test time, left and right swapped.
Channels that are not named (speeds, flags, types) are left alone; a model whose features hold
angles or other frame-dependent scalars must say so with its own layout or turn rotation and
mirrors off (p_rotate=0 and p_mirror=0, or `Layout.quarter_turns=False` for a model that should
never be turned: it can still be mirrored, which keeps its heading).

Dropping zeroes every channel of the chosen (agent, step) entries of non-focal agents and marks
them invalid (flags 0, mask False); an agent left with no valid step is cleared in `agent_mask`.
Noise is added to the xy pairs of valid observed entries, every agent, except the focal agent's
last step (the frame's origin stays at 0). Vector channels (e.g. displacements) are rotated and
dropped but not re-derived from the noisy positions.

Draws are made per scene, from a generator seeded by (seed, epoch, scene index) at the scene's
own tensor shapes, then zero-padded as the inputs are: a scene is augmented the same way
whichever batch or process it lands in, so data-parallel training sees what one process sees.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from mpbench.train.settings import TrainSettings


@dataclass(frozen=True)
class Tracks:
    index: int
    xy: tuple[int, ...] = (0,)
    vectors: tuple[int, ...] = ()
    flags: tuple[int, ...] = ()
    mask: int | None = None
    agent_mask: int | None = None
    focal: int = 0
    #: True: vectors[i] is the per-step velocity of xy[i] by the rule of
    #: `mpbench.models.features.track_channels`, re-derived after noise and drops.
    derived: bool = False
    agent_dim: int = 1
    time_dim: int = 2


@dataclass(frozen=True)
class Points:
    index: int
    xy: tuple[int, ...] = (0,)


@dataclass(frozen=True)
class Layout:
    tracks: tuple[Tracks, ...] = ()
    points: tuple[Points, ...] = ()
    #: False: the model is never turned (the trainer sets p_rotate to 0 and records it), for a
    #: model that learns the focal agent's heading from the frame rather than from its inputs.
    quarter_turns: bool = True


# cos and sin of k * 90 degrees, exactly
_COS = torch.tensor([1.0, 0.0, -1.0, 0.0])
_SIN = torch.tensor([0.0, 1.0, 0.0, -1.0])


def rotate_pairs(x: torch.Tensor, k: torch.Tensor, starts) -> torch.Tensor:
    """x (B, ..., C) with the (x, y) pairs starting at channels `starts` turned by k[b] * 90
    degrees counter-clockwise; a new tensor."""
    if not len(starts):
        return x
    shape = (x.shape[0],) + (1,) * (x.ndim - 1)
    c = _COS.to(x.dtype)[k].reshape(shape)
    s = _SIN.to(x.dtype)[k].reshape(shape)
    out = x.clone()
    for i in starts:
        a, b = x[..., i : i + 1], x[..., i + 1 : i + 2]
        out[..., i : i + 1] = c * a - s * b
        out[..., i + 1 : i + 2] = s * a + c * b
    return out


def mirror_pairs(x: torch.Tensor, m: torch.Tensor | None, starts) -> torch.Tensor:
    """x (B, ..., C) with the y of the (x, y) pairs starting at channels `starts` negated where
    m[b] (B,) bool is set (None: nowhere); a new tensor (x itself if nothing is mirrored)."""
    if m is None or not len(starts) or not bool(m.any()):
        return x
    sign = torch.where(m, -1.0, 1.0).to(x.dtype).reshape((x.shape[0],) + (1,) * (x.ndim - 1))
    out = x.clone()
    for i in starts:
        out[..., i + 1 : i + 2] = sign * x[..., i + 1 : i + 2]
    return out


def _agents_steps(t: torch.Tensor, tr: Tracks) -> tuple[int, int]:
    return t.shape[tr.agent_dim], t.shape[tr.time_dim]


def draw(inputs: tuple, layout: Layout, s: TrainSettings, seed_key) -> dict:
    """Random choices for one scene (inputs with batch size 1): "k" (1,) int64, per Tracks
    input "drop/i" (1, A, T) bool and "noise/i" (1, A, T, 2) float32, and "mirror" (1,) bool.
    The mirror is drawn last and only if p_mirror > 0, so the other draws are those of a
    recipe without it."""
    rng = np.random.default_rng(seed_key)
    k = int(rng.integers(1, 4)) if rng.random() < s.p_rotate else 0
    out = {"k": torch.tensor([k])}
    for tr in layout.tracks:
        a, t = _agents_steps(inputs[tr.index], tr)
        drop = np.zeros((1, a, t), bool)
        if rng.random() < s.p_drop:
            drop[0] = rng.random((a, t)) < s.drop_rate
            drop[0, tr.focal] = False
        noise = np.zeros((1, a, t, 2), np.float32)
        if rng.random() < s.p_noise:
            noise[0] = rng.normal(0.0, s.noise_m, (a, t, 2))
            noise[0, tr.focal, -1] = 0.0
        out[f"drop/{tr.index}"] = torch.from_numpy(drop)
        out[f"noise/{tr.index}"] = torch.from_numpy(noise)
    out["mirror"] = torch.tensor([bool(s.p_mirror > 0 and rng.random() < s.p_mirror)])
    return out


def step_velocity(pos: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """(B, A, T, 2) positions, (B, A, T) validity -> per-step velocity: the displacement from
    the previous valid step divided by the steps between; 0 at a first valid point and at
    invalid steps (`mpbench.models.features.track_channels`, in torch)."""
    steps = torch.arange(valid.shape[-1])
    idx = torch.where(valid, steps, -1)
    last = torch.cummax(idx, dim=-1).values
    prev = torch.cat([torch.full_like(last[..., :1], -1), last[..., :-1]], dim=-1)
    has_prev = valid & (prev >= 0)
    at = prev.clamp(min=0)[..., None].expand(*prev.shape, 2)
    gap = (steps - prev).clamp(min=1)[..., None].to(pos.dtype)
    return torch.where(has_prev[..., None], (pos - torch.gather(pos, -2, at)) / gap, 0.0)


def _to_bat(x: torch.Tensor, tr: Tracks) -> torch.Tensor:
    """Tracks tensor with its agent and time axes moved to 1 and 2: (B, A, T, C)."""
    return x.movedim((tr.agent_dim, tr.time_dim), (1, 2))


def _from_bat(x: torch.Tensor, tr: Tracks) -> torch.Tensor:
    return x.movedim((1, 2), (tr.agent_dim, tr.time_dim))


def _valid(x: torch.Tensor, inputs: list, tr: Tracks) -> torch.Tensor:
    """(B, A, T) bool: where the track has a valid observation."""
    if tr.mask is not None:
        return inputs[tr.mask].bool()
    if tr.flags:
        return x[..., tr.flags[0]] > 0.5
    return torch.ones(x.shape[:3], dtype=torch.bool)


def apply(inputs: tuple, target: torch.Tensor, layout: Layout, draws: dict):
    """The augmented (inputs, target): draws as collated from `draw` over the batch."""
    out = list(inputs)
    k, mirror = draws["k"], draws.get("mirror")
    for tr in layout.tracks:
        x = _to_bat(out[tr.index], tr)
        valid = _valid(x, out, tr)
        drop = draws[f"drop/{tr.index}"] & valid
        noise = draws[f"noise/{tr.index}"].to(x.dtype) * (valid & ~drop)[..., None]
        x = x.clone()
        for i in tr.xy:
            x[..., i : i + 2] += noise
        x = x.masked_fill(drop[..., None], 0.0)
        if tr.derived and tr.vectors:
            touched = (drop.any(dim=(1, 2)) | (noise != 0).any(dim=(1, 2, 3)))[:, None, None, None]
            kept = valid & ~drop
            for i, v in zip(tr.xy, tr.vectors, strict=True):
                vel = step_velocity(x[..., i : i + 2], kept)
                x[..., v : v + 2] = torch.where(touched, vel, x[..., v : v + 2])
        pairs = tuple(tr.xy) + tuple(tr.vectors)
        x = rotate_pairs(mirror_pairs(x, mirror, pairs), k, pairs)
        out[tr.index] = _from_bat(x, tr)
        if tr.mask is not None:
            out[tr.mask] = out[tr.mask].masked_fill(drop, False)
        if tr.agent_mask is not None:
            alive = (valid & ~drop).any(dim=2)
            m = out[tr.agent_mask]
            out[tr.agent_mask] = m & alive if m.dtype == torch.bool else m * alive.to(m.dtype)
    for p in layout.points:
        out[p.index] = rotate_pairs(mirror_pairs(out[p.index], mirror, p.xy), k, p.xy)
    return tuple(out), rotate_pairs(mirror_pairs(target, mirror, (0,)), k, (0,))


def layout_of(model, inputs: tuple | None = None) -> Layout | None:
    """The model's Layout: `model.augment_layout` if it has one, else read off its inputs by
    the conventions of `mpbench.models.features` (None if they do not fit).

    The conventions: a float (B, A, T, 6) input is `traj`, channels x, y, dx, dy, valid, focal
    (velocity re-derived after noise / drops), its agents focal first; a bool (B, A) input is
    its `agent_mask`; other bool inputs are masks and float (B, N, 2) inputs points (goal
    points), rotated. Any other float input is unknown: then None (no augmentation), since
    rotating some inputs and not others would teach the model nonsense. A model whose
    `augment_quarter_turns` is False gets that layout without quarter turns.
    """
    layout = getattr(model, "augment_layout", None)
    if layout is not None:
        return layout() if callable(layout) else layout
    if inputs is None:
        return None
    from mpbench.models.features import CHANNELS

    tracks, points = [], []
    masks = {i: t.shape for i, t in enumerate(inputs) if t.dtype == torch.bool}
    for i, t in enumerate(inputs):
        if t.dtype == torch.bool:
            continue
        if not t.is_floating_point():
            return None
        if t.ndim == 4 and t.shape[-1] == len(CHANNELS):
            am = next((j for j, sh in masks.items() if tuple(sh) == tuple(t.shape[:2])), None)
            c = CHANNELS.index
            tracks.append(
                Tracks(
                    i,
                    xy=(c("x"),),
                    vectors=(c("dx"),),
                    flags=(c("valid"),),
                    agent_mask=am,
                    derived=True,
                )
            )
        elif t.ndim == 3 and t.shape[-1] == 2:
            points.append(Points(i))
        else:
            return None
    if not tracks:
        return None
    turns = bool(getattr(model, "augment_quarter_turns", True))
    return Layout(tuple(tracks), tuple(points), quarter_turns=turns)
