"""This process's place among torchrun's processes: rank 0 of 1 without torchrun.

Training (`mpbench.train.loop`) and scoring (`mpbench.run.shards`) both run under `torchrun`, which
sets WORLD_SIZE and RANK; the group is torch.distributed's with the gloo backend (CPU). Rank 0
is the lead: it parses a source first (the others then read its store from the cache) and it
alone writes files.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager

from mpbench.core.errors import MpbenchError


class Group:
    """This process's place among the torchrun processes (rank 0 of 1 without torchrun)."""

    def __init__(self) -> None:
        self.world = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        self.started = False
        if self.world > 1:
            import torch.distributed as dist

            if not (dist.is_available() and dist.is_gloo_available()):
                raise MpbenchError("WORLD_SIZE > 1 but torch.distributed with gloo is missing")
            if not dist.is_initialized():
                dist.init_process_group("gloo")
                self.started = True
            self.dist = dist

    @property
    def lead(self) -> bool:
        return self.rank == 0

    def barrier(self) -> None:
        if self.world > 1:
            self.dist.barrier()

    def sum(self, values: list[float]) -> list[float]:
        if self.world == 1:
            return values
        import torch

        t = torch.tensor(values, dtype=torch.float64)
        self.dist.all_reduce(t)
        return t.tolist()

    def from_zero(self, obj):
        """Rank 0's `obj`, on every rank."""
        if self.world == 1:
            return obj
        box = [obj]
        self.dist.broadcast_object_list(box, src=0)
        return box[0]

    def to_zero(self, obj) -> list | None:
        """Every rank's `obj` in rank order, on rank 0 (None on the others)."""
        if self.world == 1:
            return [obj]
        out = [None] * self.world if self.lead else None
        self.dist.gather_object(obj, out, dst=0)
        return out

    def agree(self, value, what: str) -> None:
        """MpbenchError in every process unless all hold process 0's `value` (of `what`)."""
        if self.world == 1:
            return
        zero = self.from_zero(value)
        if self.sum([float(zero != value)])[0]:
            raise MpbenchError(
                f"the {self.world} torchrun processes disagree on {what} (process {self.rank}: "
                f"{value}, process 0: {zero}); give them the same data"
            )

    @contextmanager
    def lead_first(self) -> Iterator[None]:
        """Run the block on rank 0, then on the others (a parse rank 0 caches, the others
        read)."""
        if not self.lead:
            self.barrier()
        try:
            yield
        finally:
            if self.lead:
                self.barrier()

    def close(self) -> None:
        if self.started:
            self.dist.destroy_process_group()
