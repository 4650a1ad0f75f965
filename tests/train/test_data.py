"""`mpbench.train.data`: the train split's blocks and each epoch's pieces of them (`Shards`), and
encoding a split lazily, a scene at a time, indexed by its scenes' places in the whole split."""

from __future__ import annotations

import re

import numpy as np
import pytest
import torch

from mpbench.core.errors import MpbenchError
from mpbench.data import store
from mpbench.data.cache import SceneCache
from mpbench.data.dataset import _Part
from mpbench.train.data import Shards, encode_split
from tests.scenes import make_scene
from tests.train.standin import StandIn


def _pieces(shards: Shards, epoch: int, rank: int) -> list[list[np.ndarray]]:
    return [pieces for _, pieces in shards.epoch(0, epoch, rank)]


@pytest.mark.parametrize("n, batch, world", [(35, 16, 2), (33, 16, 2), (300, 3, 2), (101, 64, 3)])
def test_each_process_draws_its_pieces_from_its_own_blocks(n, batch, world):
    shards = Shards(n, batch, world)
    held = [shards.held(r) for r in range(world)]
    assert [h.start for h in held] == [0, *(h.stop for h in held[:-1])] and held[-1].stop == n
    per_rank = [_pieces(shards, 1, r) for r in range(world)]
    totals = [total for total, _ in shards.epoch(0, 1, 0)]
    assert len(totals) == shards.steps and all(len(p) == shards.steps for p in per_rank)
    seen = []
    for r, steps in enumerate(per_rank):
        for (piece,) in steps:
            assert len(piece) and all(held[r].start <= i < held[r].stop for i in piece)
            seen += piece.tolist()
    assert [sum(len(p[i][0]) for p in per_rank) for i in range(shards.steps)] == totals
    assert totals[0] == batch and len(set(seen)) == len(seen)  # a scene once an epoch
    assert n - batch < len(seen) <= n  # fewer than a batch waits for another epoch
    # another epoch draws other pieces from the same blocks
    assert not all(
        np.array_equal(a[0], b[0]) for a, b in zip(per_rank[0], _pieces(shards, 2, 0), strict=True)
    )


def test_one_process_of_w_micro_batches_runs_the_pieces_of_w_processes():
    for epoch in (1, 2):
        one = _pieces(Shards(35, 16, 1, micro=2), epoch, 0)
        two = zip(*(_pieces(Shards(35, 16, 2), epoch, r) for r in (0, 1)), strict=True)
        for a, (b0, b1) in zip(one, two, strict=True):
            assert all(np.array_equal(x, y) for x, y in zip(a, [*b0, *b1], strict=True))
    assert Shards(35, 16, 1, micro=2).held(0) == slice(0, 35)


def test_one_block_batches_the_epochs_permutation():
    order = np.random.default_rng([0, 3]).permutation(35)
    want = [order[i : i + 16] for i in (0, 16, 32)]
    got = [piece for (piece,) in _pieces(Shards(35, 16), 3, 0)]
    assert all(np.array_equal(a, b) for a, b in zip(got, want, strict=True))


@pytest.mark.parametrize(
    "n, batch, world, micro, short",
    [(1, 16, 2, 1, "1 train scenes"), (32, 3, 2, 2, "a batch of 3 scenes"),
     (6, 8, 6, 1, "6 train scenes")],  # the last: a block would have none
)  # fmt: skip
def test_too_few_scenes_for_the_pieces_is_a_one_line_error(n, batch, world, micro, short):
    want = f"{short} cannot feed {world} process(es) x {micro} micro-batches (a scene for each)"
    with pytest.raises(MpbenchError, match=f"^{re.escape(want)}$"):
        Shards(n, batch, world, micro)


def test_a_stretch_of_a_dataset_is_encoded_reading_each_scene_once(tmp_path, monkeypatch):
    monkeypatch.setattr(store, "CHUNK_SCENES", 4)  # several chunks
    scenes = [make_scene(1 + i % 4, seed=i, scene_id=f"s{i:02d}") for i in range(11)]
    cache = SceneCache(tmp_path / "c")
    cache.save("k", "test:x", scenes)
    ds = cache.load("k")[0]
    built = []
    real = _Part.scene
    monkeypatch.setattr(_Part, "scene", lambda self, row: built.append(row) or real(self, row))
    model = StandIn()
    split = encode_split(model, ds[5:11], None, "train", start=5)
    assert built == list(range(5, 11)) and len(split) == 6
    assert split.scene_ids == tuple(s.scene_id for s in scenes[5:])
    inputs, target = split.batch([7, 5])
    want = model.encode([scenes[7], scenes[5]])
    assert all(torch.equal(a, b) for a, b in zip(inputs, want.inputs, strict=True))
    assert torch.equal(target, want.target.float())
    assert all(
        torch.equal(a, b)
        for a, b in zip(split.scene(9), model.encode([scenes[9]]).inputs, strict=True)
    )
