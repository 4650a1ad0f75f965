"""Resumable training (`mpbench train --resume`): the whole loop state after every epoch.

After each epoch, process 0 writes `CKPT.resume.pt` atomically beside the checkpoint: the
weights, Adam's and the plateau schedule's state, the best epoch so far with its weights, the
history, whether training has decided to stop, the code of each stretch so far (the
checkpoint's "trained_by"), and the torch and numpy random states, with the run's identity
(model, config, task, data and val hashes, settings, processes, the content digest of the
`--init` checkpoint). A killed training keeps every finished epoch: `--resume` with the same
arguments continues after the last one and ends with the weights and history an uninterrupted
run writes (each epoch's batches and augmentations are drawn from (seed, epoch), so nothing
else carries over); its checkpoint says where it was resumed ("resumed_after") and by which
code. A state of another run is an error naming what differs. The file is removed once the
checkpoint is final; `--resume` of a finished training leaves its checkpoint as it is.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from mpbench.core.atomic import atomic_write
from mpbench.core.errors import MpbenchError, first_line
from mpbench.models.checkpoint import jsonable
from mpbench.train.settings import TrainSettings

#: Settings that may change between a run and its resumption: they do not change what is
#: computed, only how fast (float rounding aside).
FREE_SETTINGS = ("num_threads",)
IDENTITY_KEYS = (
    "task", "select_ks", "data", "data_hash", "val_hash", "map", "world_size", "init",
)  # fmt: skip


def state_path(out: Path) -> Path:
    """Where the resume state of checkpoint `out` lives."""
    out = Path(out)
    return out.with_name(f"{out.stem}.resume.pt")


def identity(name: str, config: dict, meta: dict) -> dict:
    """What a resumed run must share with the one that wrote the state."""
    settings = {k: v for k, v in meta["settings"].items() if k not in FREE_SETTINGS}
    ident = {"model": name, "config": config, "settings": settings}
    return jsonable({**ident, **{k: meta.get(k) for k in IDENTITY_KEYS}})


@dataclass
class LoopState:
    """The loop after `epoch` epochs: what `mpbench train` needs to go on from there."""

    epoch: int
    module: dict
    optimizer: dict
    plateau: dict
    history: list
    best: dict | None
    best_state: dict | None
    stopped: str | None = None
    resumed_after: list = field(default_factory=list)
    #: the code of each stretch so far (`mpbench.train.prepare.stretch`); [] in a state
    #: written before it was kept
    trained_by: list = field(default_factory=list)
    torch_rng: torch.Tensor | None = None  #: filled by `save`, read by `restore_random`
    numpy_rng: dict | None = None


#: What every state holds; the others were added later (a state written before lacks them).
REQUIRED = ("epoch", "module", "optimizer", "plateau", "history", "best", "best_state",
            "torch_rng", "numpy_rng")  # fmt: skip


def save(path: Path, state: LoopState, ident: dict) -> None:
    """Write `state` with the run's identity and the current random states, atomically."""
    key, pos, has_gauss, gauss = np.random.get_state()[1:]  # noqa: NPY002 (the global stream)
    blob = {
        "identity": ident,
        **vars(state),
        "history": jsonable(state.history),
        "best": jsonable(state.best),
        "trained_by": jsonable(state.trained_by),
        "torch_rng": torch.get_rng_state(),
        "numpy_rng": {
            "key": torch.from_numpy(key.astype(np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "gauss": float(gauss),
        },
    }
    atomic_write(path, lambda f: torch.save(blob, f))


def load(path: Path, ident: dict) -> LoopState | None:
    """The state at `path` (None if there is none); MpbenchError naming the file if it is
    unreadable or was written by another run."""
    if not path.is_file():
        return None
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:
        raise MpbenchError(
            f"--resume: {path} is not a readable resume state [{first_line(e)}]"
        ) from None
    if not isinstance(blob, dict) or "identity" not in blob:
        raise MpbenchError(f"--resume: {path} is not a resume state")
    theirs = with_new_defaults(blob["identity"])
    differ = [k for k in ident if ident[k] != theirs.get(k)]
    if differ:
        raise MpbenchError(
            f"--resume: {path} was written by another run (it differs in {', '.join(differ)}); "
            "resume with the same arguments, or delete it to start again"
        )
    lacking = [k for k in REQUIRED if k not in blob]
    if lacking:
        raise MpbenchError(f"--resume: {path} is not a resume state (no {', '.join(lacking)})")
    return LoopState(**{k: blob[k] for k in LoopState.__dataclass_fields__ if k in blob})


def finished(out: Path, ident: dict) -> dict | None:
    """The final checkpoint at `out` if it is one of this run (it says why it stopped, no
    state is left, and its identity is `ident`); None otherwise. `--resume` of a finished
    training then does nothing, where it would train again from scratch over the result."""
    from mpbench.models.checkpoint import read_checkpoint

    if state_path(out).is_file() or not Path(out).is_file():
        return None
    try:
        ckpt = read_checkpoint(out)
    except MpbenchError:
        return None
    if "stopped" not in ckpt or "history" not in ckpt:
        return None
    theirs = with_new_defaults(identity(ckpt["model"], ckpt.get("config"), ckpt))
    return ckpt if all(ident[k] == theirs.get(k) for k in ident) else None


def with_new_defaults(ident: dict) -> dict:
    """`ident` with each setting it lacks at its default: a state written before a setting
    existed ran as that default does (a new setting's default keeps the old behaviour), so an
    upgrade of mpbench does not orphan a training in progress."""
    defaults = jsonable(vars(TrainSettings()))
    settings = {**defaults, **ident.get("settings", {})}
    return {**ident, "settings": {k: v for k, v in settings.items() if k not in FREE_SETTINGS}}


def restore_random(state: LoopState) -> None:
    """Set the torch and numpy global random states to those saved with `state`."""
    rng = state.numpy_rng
    key = rng["key"].numpy().astype(np.uint32)
    np.random.set_state(("MT19937", key, rng["pos"], rng["has_gauss"], rng["gauss"]))  # noqa: NPY002
    torch.set_rng_state(state.torch_rng)
