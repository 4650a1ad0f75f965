"""Training the registry's torch models: `mpbench train MODEL --data SOURCE --out CKPT`.

- `settings.TrainSettings`: every default (the paper's recipe: Adam 1e-3, batch 64, the loss
  weights 0.75 / 1 / 0.5, LR halved on plateaus, the three augmentations).
- `loss.loss`: alpha * NLL + beta * ADE + gamma * FDE (mixture NLL, winner-takes-all ADE / FDE).
- `augment`: dropped points, quarter turns, position noise, on encoded batches.
- `data`: splits encoded once and kept in memory, the train split cut into fixed blocks (each
  process encodes and holds only its own), each epoch's seeded batches of them.
- `loop.train`: the loop, validation each epoch, the best checkpoint; data-parallel processes
  under `torchrun` (gloo): `torchrun --nproc_per_node=W -m mpbench train MODEL ...` takes the
  arguments of `mpbench train`. It runs a `trainer.Trainer` on the `prepare.Run` of its
  arguments: setup (model, data, shards, encoding, optimiser, resume; what it starts from in
  `prepare`), one epoch, validate (`validate.evaluate`), the stop rule, save; `build` makes the
  model and loads the splits.
- `resume`: the loop's state after every epoch, for `mpbench train --resume`.
- checkpoints are a file format of the models' (`mpbench.models.checkpoint`: written here, read
  wherever a model loads its weights); `checkpoint_info` and `read_checkpoint` are handed on.

Importing the package does not import torch (the CLI's parser reads `TrainSettings`'s defaults
for its help); the names below load their module on first use (the loss is
`mpbench.train.loss.loss`: the package's `loss` is its module).
"""

import importlib

_HOMES = {
    "TrainSettings": "mpbench.train.settings",
    "checkpoint_info": "mpbench.models.checkpoint",
    "read_checkpoint": "mpbench.models.checkpoint",
    "train": "mpbench.train.loop",
}
__all__ = sorted(_HOMES)


def __getattr__(name: str):
    if name not in _HOMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(_HOMES[name]), name)
