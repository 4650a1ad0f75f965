"""Data-parallel training: micro-batches against one forward of the whole batch, 2 processes
under torchrun against one process of 2 micro-batches (the same weights, each process encoding
only its own stretch of the train split), and processes that disagree on the data."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from mpbench.core.errors import MpbenchError
from mpbench.data.bulk import LoadOptions
from mpbench.train import TrainSettings, loop, prepare, read_checkpoint, train
from mpbench.train.data import Shards
from tests.train.standin import (  # noqa: F401 (fixtures)
    DATA,
    cache_fixture,
    registered,
    train_standin,
)

ROOT = Path(__file__).resolve().parents[2]

#: `mpbench train ARGS` with every `encode_split` of the process noted in SPY_DIR/RANK.jsonl.
SPY = """
import json, os, sys
from mpbench.cli import main
from mpbench.train import prepare
real = prepare.encode_split
def spy(model, scenes, maps, name, progress=False, start=0):
    out = real(model, scenes, maps, name, progress, start)
    with open(os.path.join(os.environ["SPY_DIR"], os.environ["RANK"] + ".jsonl"), "a") as f:
        f.write(json.dumps([name, start, list(out.scene_ids)]) + "\\n")
    return out
prepare.encode_split = spy
sys.exit(main(["train", *sys.argv[1:]]))
"""


def _gloo() -> bool:
    import torch.distributed as dist

    return dist.is_available() and dist.is_gloo_available()


class _Joined(Shards):
    """The pieces of two micro-batches as one."""

    def epoch(self, seed: int, epoch: int, rank: int):
        for total, pieces in super().epoch(seed, epoch, rank):
            yield total, [np.concatenate(pieces)]


def test_micro_batches_give_the_gradient_of_the_whole_batch(tmp_path, cache, monkeypatch):
    """One forward of 16 scenes against two of 8 (the same two blocks' pieces), gradients
    accumulated: the same training to float32 rounding (the sum runs in another order; ~1e-8
    after 8 Adam steps, 1e-6 allowed). The stand-in has no weight whose exact gradient is zero;
    the paper's models have (attention key biases: softmax ignores a shift), and there Adam
    turns rounding noise into steps of up to lr, so their weights differ by up to ~lr per step
    between the two ways."""
    two = train_standin(tmp_path / "two.pt", cache, epochs=2, max_scenes=32, micro_batches=2)

    def joined(n, batch, world, micro):
        return _Joined(n, batch, world, 2)

    monkeypatch.setattr(prepare, "Shards", joined)
    one = train_standin(tmp_path / "one.pt", cache, epochs=2, max_scenes=32)
    w1, w2 = (read_checkpoint(tmp_path / f)["state_dict"] for f in ("one.pt", "two.pt"))
    assert one["epoch"] == two["epoch"]
    for k, w in w2.items():
        torch.testing.assert_close(w, w1[k], rtol=0, atol=1e-6)


@pytest.mark.skipif(not _gloo(), reason="torch.distributed with the gloo backend is unavailable")
def test_two_processes_train_as_one_on_the_same_global_batch(tmp_path, cache, monkeypatch):
    """torchrun, 2 processes x 8 scenes of each global batch of 16, against 1 process running
    the same 16 scenes as its two pieces (micro_batches=2), one thread each: the same
    arithmetic, so the same weights bit for bit, with a paper model and its augmentations.
    Each process encodes only its half of the train split; process 0 alone encodes val."""
    name, threads = "set_transformer_goals", "1"
    common = ["--data", DATA, "--epochs", "2", "--batch", "16", "--max-scenes", "32",
              "--cache-dir", str(cache), "--threads", threads]  # fmt: skip
    settings = TrainSettings(epochs=2, batch=16, max_scenes=32, micro_batches=2, num_threads=1)
    encoded = {}
    real = prepare.encode_split

    def spy(model, scenes, maps, split, progress=False, start=0):
        out = real(model, scenes, maps, split, progress, start)
        encoded[split] = list(out.scene_ids)
        return out

    monkeypatch.setattr(prepare, "encode_split", spy)
    one = train(name, DATA, "auto", tmp_path / "one.pt", settings,
                load_options=LoadOptions(cache_dir=cache), progress=False)  # fmt: skip
    (tmp_path / "spy.py").write_text(SPY)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": threads,
           "SPY_DIR": str(tmp_path)}  # fmt: skip
    run = subprocess.run(
        [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
         str(tmp_path / "spy.py"), name, "--out", str(tmp_path / "two.pt"), *common],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-3000:]
    two = read_checkpoint(tmp_path / "two.pt")
    assert two["world_size"] == 2 and two["epoch"] == one["epoch"]
    w1 = read_checkpoint(tmp_path / "one.pt")["state_dict"]
    assert all(torch.equal(w, w1[k]) for k, w in two["state_dict"].items())
    assert [r["train"] for r in two["history"]] == [r["train"] for r in one["history"]]
    assert two["val"] == one["val"]
    ranks = [[json.loads(line) for line in (tmp_path / f"{r}.jsonl").read_text().splitlines()]
             for r in (0, 1)]  # fmt: skip
    assert ranks[0] == [["train", 0, encoded["train"][:16]], ["val", 0, encoded["val"]]]
    assert ranks[1] == [["train", 16, encoded["train"][16:]]]  # its half, and no val


def test_processes_that_disagree_on_the_data_stop_with_one_line():
    group = loop.Group()  # one process, given the collectives of two
    group.world, group.rank = 2, 1
    group.from_zero = lambda value: (64, "abc")
    group.sum = lambda values: values
    group.agree((64, "abc"), "the train split")
    with pytest.raises(MpbenchError) as e:
        group.agree((63, "abd"), "the train split (scenes, content hash)")
    assert str(e.value) == (
        "the 2 torchrun processes disagree on the train split (scenes, content hash) (process "
        "1: (63, 'abd'), process 0: (64, 'abc')); give them the same data"
    )
