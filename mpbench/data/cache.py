"""A cache of parsed scenes, keyed by the content of the files they came from.

One pack per load: every scene's arrays concatenated into a folder of `.npy` files (no pickle),
memory-mapped copy-on-write on a repeat load, so thousands of scenes come back as views in a few
tenths of a second and the operating system pages their data in as it is used. The key is a
digest of the loader's version and the source files' contents (and names, which give scene ids):
an edited file changes the key even when its name and mtime do not.

Location: `$MPBENCH_CACHE_DIR`, else `$XDG_CACHE_HOME/mpbench`, else `~/.cache/mpbench`;
`--cache-dir` overrides it and `--no-cache` bypasses it. Deleting the folder is always safe.
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from mpbench import __version__
from mpbench.errors import DataError
from mpbench.scene import Scene

#: Bump when parsing changes what a file turns into: old packs then miss instead of lying.
CACHE_FORMAT = 1
_COMPLETE = "COMPLETE"  #: written last: a pack without it is unfinished


def default_cache_dir() -> Path:
    if os.environ.get("MPBENCH_CACHE_DIR"):
        return Path(os.environ["MPBENCH_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "mpbench"


@functools.cache
def code_digest() -> str:
    """A digest of the code that turns files into scenes and maps (`mpbench/scene.py`,
    `mpbench/data/`, `mpbench/maps/`): any edit to it makes every cached pack miss, so a pack
    never outlives the code that wrote it, whether or not CACHE_FORMAT was bumped."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha1()
    for f in sorted([root / "scene.py", *root.glob("data/**/*.py"), *root.glob("maps/**/*.py")]):
        h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def cache_key(*parts: str) -> str:
    h = hashlib.sha1(f"mpbench {__version__} cache {CACHE_FORMAT} {code_digest()}".encode())
    for p in parts:
        h.update(b"\0" + p.encode())
    return h.hexdigest()


def _strs(values: list[str]) -> np.ndarray:
    return np.asarray(values, dtype=str) if values else np.zeros(0, dtype="<U1")


def pack(scenes: list[Scene], rejected: list[DataError]) -> dict[str, np.ndarray]:
    """Scenes and rejections -> flat arrays (no object arrays, so no pickle on load)."""
    cat = np.concatenate
    return {
        "n_agents": np.array([s.n_agents for s in scenes], np.int64),
        "n_steps": np.array([s.xy.shape[1] for s in scenes], np.int64),
        "t_obs": np.array([s.t_obs for s in scenes], np.int64),
        "focal": np.array([s.focal for s in scenes], np.int64),
        "av": np.array([s.av for s in scenes], np.int64),
        "dt": np.array([s.dt for s in scenes], np.float64),
        "source": _strs([s.source for s in scenes]),
        "scene_id": _strs([s.scene_id for s in scenes]),
        "city": _strs([s.city for s in scenes]),
        "map_ref": _strs([s.map_ref or "" for s in scenes]),
        "xy": cat([s.xy.reshape(-1, 2) for s in scenes]) if scenes else np.zeros((0, 2)),
        "valid": cat([s.valid.ravel() for s in scenes]) if scenes else np.zeros(0, bool),
        "timestamps": cat([s.timestamps for s in scenes]) if scenes else np.zeros(0),
        "track_ids": _strs([t for s in scenes for t in s.track_ids]),
        "object_types": _strs([t for s in scenes for t in s.object_types]),
        "categories": cat([s.categories for s in scenes]) if scenes else np.zeros(0, np.int8),
        "rejected": _strs([f"{e.path}\0{e.kind}\0{e.reason}" for e in rejected]),
    }


def unpack(a: dict[str, np.ndarray]) -> tuple[list[Scene], list[DataError]]:
    n_agents, n_steps = a["n_agents"], a["n_steps"]
    agent_end = np.cumsum(n_agents)
    step_end = np.cumsum(n_steps)
    cell_end = np.cumsum(n_agents * n_steps)
    scenes = []
    for i in range(len(n_agents)):
        a0, a1 = agent_end[i] - n_agents[i], agent_end[i]
        c0, c1 = cell_end[i] - n_agents[i] * n_steps[i], cell_end[i]
        shape = (int(n_agents[i]), int(n_steps[i]))
        scenes.append(
            Scene(
                source=str(a["source"][i]),
                scene_id=str(a["scene_id"][i]),
                city=str(a["city"][i]),
                xy=a["xy"][c0:c1].reshape(*shape, 2),
                valid=a["valid"][c0:c1].reshape(shape),
                t_obs=int(a["t_obs"][i]),
                track_ids=a["track_ids"][a0:a1],
                object_types=a["object_types"][a0:a1],
                categories=a["categories"][a0:a1],
                focal=int(a["focal"][i]),
                av=int(a["av"][i]),
                timestamps=a["timestamps"][step_end[i] - n_steps[i] : step_end[i]],
                dt=float(a["dt"][i]),
                map_ref=str(a["map_ref"][i]) or None,
            )
        )
    rejected = [DataError(*str(r).split("\0")) for r in a["rejected"]]
    return scenes, rejected


class SceneCache:
    """Packs of parsed scenes under one folder, one `scenes-<key>/` of `.npy` files per key."""

    def __init__(self, root: Path | None = None):
        self.root = Path(root) if root else default_cache_dir()

    def path(self, key: str) -> Path:
        return self.root / f"scenes-{key}"

    def load(self, key: str) -> tuple[list[Scene], list[DataError]] | None:
        """The cached pack for `key`, or None if absent or unreadable (then it is rebuilt)."""
        path = self.path(key)
        if not (path / _COMPLETE).is_file():
            return None
        try:
            arrays = {f.stem: np.load(f, mmap_mode="c") for f in path.glob("*.npy")}
            # Plain ndarray views of the maps: np.memmap's slicing is ~10x slower.
            return unpack({k: a.view(np.ndarray) for k, a in arrays.items()})
        except (OSError, ValueError, KeyError, IndexError):
            return None

    def save(self, key: str, scenes: list[Scene], rejected: list[DataError]) -> Path:
        """Write a new pack beside the old, then swap it in: a killed load leaves no half pack."""
        self.root.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(dir=self.root, prefix=".tmp-"))
        try:
            for name, arr in pack(scenes, rejected).items():
                np.save(tmp / f"{name}.npy", arr, allow_pickle=False)
            (tmp / _COMPLETE).write_text(f"{len(scenes)} scenes, {len(rejected)} rejected\n")
            dest = self.path(key)
            if dest.exists():  # an unreadable pack under the same key: replace it
                old = dest.rename(self.root / f".old-{key}-{os.getpid()}")
                shutil.rmtree(old, ignore_errors=True)
            tmp.rename(dest)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return dest
