"""Deterministic train / val / test splits of any source, by a hash of each scene's id.

The Argoverse 1 sample is one folder of unknown split, so mpbench defines its own: a scene goes to
train, val or test by where `blake2b(f"{SPLIT_SEED}:{scene_id}")` falls in [0, 1) against the
shares 80 / 10 / 10. The assignment depends on the scene id alone, so it is stable when files are
added, removed or reordered, and the same on every machine.
"""

from __future__ import annotations

import hashlib

from mpbench.errors import MpbenchError
from mpbench.scene import Scene

SPLITS = ("train", "val", "test")
SPLIT_SHARES = (0.8, 0.1, 0.1)
SPLIT_SEED = "mpbench-split-1"
ALL = "all"


def split_of(scene_id: str, seed: str = SPLIT_SEED) -> str:
    h = hashlib.blake2b(f"{seed}:{scene_id}".encode(), digest_size=8).digest()
    u = int.from_bytes(h, "big") / 2**64
    edge = 0.0
    for name, share in zip(SPLITS, SPLIT_SHARES, strict=True):
        edge += share
        if u < edge:
            return name
    return SPLITS[-1]


def check_split(split: str) -> None:
    if split != ALL and split not in SPLITS:
        raise MpbenchError(f"--split {split!r}: choose one of {', '.join((*SPLITS, ALL))}")


def select_split(scenes: list[Scene], split: str) -> list[Scene]:
    check_split(split)
    if split == ALL:
        return scenes
    return [s for s in scenes if split_of(s.scene_id) == split]
