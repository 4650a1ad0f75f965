"""Train / val / test splits: a dataset's own folders where it has them, else a hash of the id.

**Official splits.** Argoverse ships its splits as folders: Argoverse 1 `train/`, `val/`,
`test_obs/` (each holding `data/*.csv`), Argoverse 2 `train/`, `val/`, `test/` (each holding one
folder per scenario). A source path that holds two or more such folders is an official layout:
`--split val` reads `PATH/val`, `--split test` reads `test/` or `test_obs/`, `all` reads every one
present. A path that *is* one of them (`.../val`, or `.../val/data` for Argoverse 1) is that split
whole: `--split val` or `all` reads all of it, another split is an error.

**Hash splits.** A source without splits of its own (the Argoverse 1 sample is one folder of
unknown split) is split by mpbench: a scene goes to train, val or test by where
`blake2b(f"{SPLIT_SEED}:{scene_id}")` falls in [0, 1) against the shares 80 / 10 / 10. The
assignment depends on the scene id alone, so it is stable when files are added, removed or
reordered, and the same on every machine.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from mpbench.core.errors import MpbenchError
from mpbench.core.scene import Scene
from mpbench.data.dataset import Dataset

SPLITS = ("train", "val", "test")
SPLIT_SHARES = (0.8, 0.1, 0.1)
SPLIT_SEED = "mpbench-split-1"
ALL = "all"
#: The folder names each split has in the datasets' own layouts (Argoverse 1 calls test test_obs).
OFFICIAL_FOLDERS = {"train": ("train",), "val": ("val",), "test": ("test", "test_obs")}
#: A folder holding this many split folders is an official layout.
MIN_OFFICIAL_FOLDERS = 2
#: How a run's split was chosen (`RunHeader.split_kind`).
OFFICIAL, HASH, GENERATED = "official", "hash", "generated"


@dataclass(frozen=True)
class OfficialLayout:
    """Where a source path's official splits are: `folders` maps each split present to its
    folder (a path holding the split folders), or `own` names the split the path itself is."""

    path: Path
    folders: dict[str, Path] = field(default_factory=dict)
    own: str | None = None

    def folder(self, split: str, spec: str) -> Path:
        """The folder of `split`; MpbenchError naming the source if it has none."""
        if split not in self.folders:
            have = ", ".join(self.folders)
            raise MpbenchError(f"{spec}: no official {split} folder (it has {have})")
        return self.folders[split]


def _split_named(name: str) -> str | None:
    return next((s for s, names in OFFICIAL_FOLDERS.items() if name in names), None)


def official_layout(path: Path) -> OfficialLayout | None:
    """The official split layout at `path`, or None if it has none (then hash splits apply)."""
    if path.is_dir():
        folders = {}
        for split, names in OFFICIAL_FOLDERS.items():
            hit = next((path / n for n in names if (path / n).is_dir()), None)
            if hit is not None:
                folders[split] = hit
        if len(folders) >= MIN_OFFICIAL_FOLDERS:
            return OfficialLayout(path, folders)
    resolved = path.resolve()
    name = resolved.parent.name if resolved.name == "data" else resolved.name
    own = _split_named(name) if path.is_dir() else None
    return OfficialLayout(path, own=own) if own else None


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


def select_split(scenes: Sequence[Scene], split: str) -> Sequence[Scene]:
    """The scenes of `split`: a Dataset selects by the scene ids alone, decoding no scene."""
    check_split(split)
    if split == ALL:
        return scenes
    if isinstance(scenes, Dataset):
        return scenes.where(lambda sid: split_of(sid) == split)
    return [s for s in scenes if split_of(s.scene_id) == split]
