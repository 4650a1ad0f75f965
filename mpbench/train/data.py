"""Encoded splits in memory, batches in a seeded order, and their shards across processes.

Each split is encoded once, scene by scene (`model.encode([scene], maps)`), and kept in memory;
a batch is collated from its scenes' tensors by zero padding every axis on which they differ
(agents, map elements), which is what a batch encoding does: `check_collation` verifies that on
the first scenes and refuses a model for which it does not hold. Padding to the batch's own
largest scene (not the split's) keeps attention over agents as cheap as in prediction.

The order of epoch e is a permutation seeded by (seed, e). A global batch of B scenes is split
into W contiguous shards of B / W (`numpy.array_split`), one per process, each optionally cut
into micro-batches whose gradients are accumulated; a last batch with fewer scenes than pieces
is dropped, so that every piece has a scene.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from mpbench.errors import MpbenchError


@dataclass
class EncodedSplit:
    """inputs: per scene, the model's input tensors with batch size 1; target (N, T, 2)."""

    inputs: list[tuple[torch.Tensor, ...]]
    target: torch.Tensor
    scene_ids: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.inputs)

    def batch(self, idx) -> tuple[tuple[torch.Tensor, ...], torch.Tensor]:
        idx = np.asarray(idx)
        return collate([self.inputs[i] for i in idx]), self.target[torch.from_numpy(idx)]


def _tensors(batch, name: str) -> tuple[torch.Tensor, ...]:
    inputs = tuple(batch.inputs)
    if not all(isinstance(t, torch.Tensor) for t in inputs):
        kinds = ", ".join(type(t).__name__ for t in inputs)
        raise MpbenchError(f"model {name!r}: encode gave inputs that are not all tensors ({kinds})")
    return inputs


def encode_split(model, scenes, maps, name: str, progress: bool = False) -> EncodedSplit:
    """Every scene encoded alone; MpbenchError if one has no target (no future)."""
    from tqdm import tqdm

    inputs, targets = [], []
    for s in tqdm(
        scenes, desc=f"encode {name}", unit="scene", disable=not progress or None, leave=False
    ):
        b = model.encode([s], maps)
        if b.target is None:
            raise MpbenchError(f"scene {s.scene_id} has no future to train on")
        inputs.append(_tensors(b, model.name))
        targets.append(b.target.to(torch.float32))
    return EncodedSplit(inputs, torch.cat(targets), tuple(s.scene_id for s in scenes))


def collate(items: list[tuple[torch.Tensor, ...]]) -> tuple[torch.Tensor, ...]:
    """Per-scene input tuples (batch size 1 each) -> one tuple of batched tensors, each zero
    (False) padded to the largest size of every axis."""
    out = []
    for parts in zip(*items, strict=True):
        shapes = {tuple(p.shape[1:]) for p in parts}
        if len(shapes) == 1:
            out.append(torch.cat(parts))
            continue
        ndims = {len(s) for s in shapes}
        if len(ndims) > 1:
            raise MpbenchError(f"cannot batch inputs of different ranks: {sorted(shapes)}")
        size = [max(s[d] for s in shapes) for d in range(ndims.pop())]
        big = parts[0].new_zeros((sum(p.shape[0] for p in parts), *size))
        row = 0
        for p in parts:
            big[(slice(row, row + p.shape[0]), *(slice(0, n) for n in p.shape[1:]))] = p
            row += p.shape[0]
        out.append(big)
    return tuple(out)


def check_collation(model, scenes, maps, n: int = 8) -> None:
    """MpbenchError unless collating single-scene encodings equals encoding the scenes at once
    (the trainer's cache relies on it)."""
    scenes = scenes[:n]
    if len(scenes) < 2:
        return
    together = _tensors(model.encode(scenes, maps), model.name)
    alone = collate([_tensors(model.encode([s], maps), model.name) for s in scenes])
    for i, (a, b) in enumerate(zip(together, alone, strict=True)):
        same = a.shape == b.shape and (
            torch.equal(a, b) if not a.is_floating_point() else torch.allclose(a, b, atol=1e-6)
        )
        if not same:
            raise MpbenchError(
                f"model {model.name!r}: input {i} of a batch encoding ({tuple(a.shape)}) is not "
                f"the zero-padded single-scene encodings ({tuple(b.shape)}); mpbench train "
                "caches scenes encoded one by one and needs encode to pad with zeros"
            )


def epoch_order(n: int, seed: int, epoch: int) -> np.ndarray:
    return np.random.default_rng([seed, epoch]).permutation(n)


def global_batches(order: np.ndarray, batch: int, pieces: int) -> list[np.ndarray]:
    """Consecutive batches of `batch` scenes; a last one of fewer than `pieces` is dropped."""
    out = [order[i : i + batch] for i in range(0, len(order), batch)]
    return [b for b in out if len(b) >= pieces]


def shard(batch: np.ndarray, rank: int, world: int, micro: int = 1) -> list[np.ndarray]:
    """Process `rank`'s pieces of a global batch: the batch cut into world * micro contiguous
    pieces (`numpy.array_split`), `micro` consecutive ones per process. One process with
    micro = W runs exactly the pieces W processes run with micro = 1."""
    return np.array_split(batch, world * micro)[rank * micro : (rank + 1) * micro]
