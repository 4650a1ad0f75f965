"""Training the registry's torch models: `mpbench train MODEL --data SOURCE --out CKPT`.

- `settings.TrainSettings`: every default (the paper's recipe: Adam 1e-3, batch 64, the loss
  weights 0.75 / 1 / 0.5, LR halved on plateaus, the three augmentations).
- `loss.loss`: alpha * NLL + beta * ADE + gamma * FDE (mixture NLL, winner-takes-all ADE / FDE).
- `augment`: dropped points, quarter turns, position noise, on encoded batches.
- `data`: splits encoded once and cached in memory, seeded batch order, shards.
- `loop.train`: the loop, validation each epoch, the best checkpoint; data-parallel processes
  under `torchrun` (gloo): `torchrun --nproc_per_node=W -m mpbench.train MODEL ...` takes the
  arguments of `mpbench train`.
- `checkpoint`: reading checkpoints with clear errors, `checkpoint_info` for reports.
"""

from mpbench.train.checkpoint import checkpoint_info, read_checkpoint
from mpbench.train.loop import train
from mpbench.train.loss import loss
from mpbench.train.settings import TrainSettings

__all__ = ["TrainSettings", "checkpoint_info", "loss", "read_checkpoint", "train"]
