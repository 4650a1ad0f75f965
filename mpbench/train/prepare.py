"""What a training starts from, before its first epoch: its arguments (`Run`), the `--init`
weights (`init_weights`), the data (`TrainData`), what the checkpoint records of the run
(`describe`) and of the code that ran each stretch of it (`stretch`).

Free functions of a `Run` and the model, called by `mpbench.train.trainer.Trainer.setup` in this
order; the optimiser, the augmentation layout and the resume state stay in the Trainer, whose
state they are.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import torch

from mpbench.core.errors import MpbenchError
from mpbench.run.distributed import Group
from mpbench.train.build import load_scenes, seen_digests
from mpbench.train.data import EncodedSplit, Shards, check_collation, encode_split
from mpbench.train.settings import TrainSettings
from mpbench.train.validate import SELECT_SPLIT

if TYPE_CHECKING:
    from mpbench.core.task import Task
    from mpbench.data.bulk import LoadOptions
    from mpbench.train import augment as aug


@dataclass(frozen=True)
class Run:
    """One training's arguments, as `mpbench.train.loop.train` resolved them."""

    name: str  #: the registered model
    data: str  #: the source spec
    map_spec: str
    out: Path  #: the checkpoint (its sidecar and resume state beside it)
    settings: TrainSettings
    imports: Sequence[str]  #: modules that register models
    load_options: LoadOptions  #: with the task set
    progress: bool
    group: Group
    task: Task
    device: torch.device | None  #: None: the CPU
    model_args: dict
    resume: bool  #: go on from a killed run's state, if there is one
    #: `--k`: the epoch is selected at the largest up to the modes (None: the task's rule)
    select_ks: tuple[int, ...] | None = None
    #: `--init`: the checkpoint whose weights the model starts from (`mpbench.train.init`)
    init: Path | None = None


@dataclass
class TrainData:
    """This process's data: its shard of the train split encoded, val encoded (process 0 only,
    else None), and what the checkpoint records of them."""

    shards: Shards
    train: EncodedSplit
    val: EncodedSplit | None
    train_hash: str
    val_hash: str
    val_scenes: int
    seen: dict  #: the digests of the scenes trained and selected on (`SEEN`)
    encode_seconds: float


def init_weights(run: Run, model) -> dict:
    """The `--init` checkpoint's weights loaded into `model` and the parameters outside
    `--train-only` frozen (`mpbench.train.init`); what the checkpoint records of it ({} without)."""
    from mpbench.train import init

    only = run.settings.train_only
    if only and run.init is None:
        raise MpbenchError("--train-only needs --init: the frozen weights must be trained ones")
    if run.init is not None and Path(run.init).resolve() == run.out.resolve():
        raise MpbenchError(f"--init {run.init}: the same file as --out; write elsewhere")
    module = model.module
    init.check_prefixes(module, only, run.name)
    started = {}
    if run.init is not None:
        started = init.start_from(module, run.name, run.task, run.init, only)
    init.freeze_outside(module, only)
    return started


def load_data(run: Run, model, lead: bool) -> TrainData:
    """Train and val loaded (checked the same train split in every process, and disjoint from
    val), this process's stretch of train encoded for `model`, and val if `lead` (process 0)."""
    from mpbench.core.log import say
    from mpbench.data.identity import check_disjoint
    from mpbench.maps.provider import open_maps

    s, group = run.settings, run.group
    show = run.progress and lead
    if show:  # a log file gets no progress bars (tqdm draws on a terminal only)
        say(f"{run.name}: loading splits train and {SELECT_SPLIT} of {run.data}")
    train, train_hash = load_scenes(run.data, "train", s.max_scenes, run.load_options, group,
                                    run.task)  # fmt: skip
    val, val_hash = load_scenes(run.data, SELECT_SPLIT, s.max_val_scenes, run.load_options,
                                group, run.task)  # fmt: skip
    group.agree((len(train), train_hash), "the train split (scenes, content hash)")
    check_disjoint(train, f"split train of {run.data}", val, f"split {SELECT_SPLIT}")
    seen = seen_digests(train, val)
    shards = Shards(len(train), s.batch, group.world, s.micro_batches)
    held = shards.held(group.rank)
    maps = open_maps(run.map_spec)
    t_enc = time.perf_counter()
    own = train[held]  # a view: a Dataset or list slice
    check_collation(model, own, maps)
    if show:
        say(f"{run.name}: encoding {len(own)} train and {len(val)} {SELECT_SPLIT} scenes")
    tr = encode_split(model, own, maps, "train", show, held.start)
    va = encode_split(model, val, maps, "val", show) if lead else None
    encode_s = time.perf_counter() - t_enc
    if show:
        say(f"{run.name}: encoded in {encode_s:.0f} s; training")
    return TrainData(shards, tr, va, train_hash, val_hash, len(val), seen, encode_s)


def describe(
    run: Run,
    data: TrainData,
    layout: aug.Layout | None,
    settings: TrainSettings,
    started_from: dict,
) -> dict:
    """What the checkpoint records of the run besides the epochs: the task, the data and its
    hashes, the processes, the `--init` start, the augmentations and the `settings` used."""
    import mpbench

    return {
        "task": run.task.to_json(),
        "selected_on": SELECT_SPLIT,
        **({"select_ks": list(run.select_ks)} if run.select_ks is not None else {}),
        "data": run.data,
        "data_hash": data.train_hash,
        "val_hash": data.val_hash,
        "map": run.map_spec,
        "train_scenes": data.shards.n,
        "val_scenes": data.val_scenes,
        "world_size": run.group.world,
        **({"device": str(run.device)} if run.device is not None else {}),
        "encode_seconds": data.encode_seconds,
        **started_from,
        "augment": "off" if layout is None else repr(layout),
        "settings": asdict(settings),
        "mpbench_version": mpbench.__version__,
        "torch_version": str(torch.__version__),
    }


def stretch(name: str, after_epoch: int) -> dict:
    """The code that trains model `name` in this process, from after `after_epoch` (0: from
    the start; a resumed run goes on after its last finished epoch): when it started (UTC),
    mpbench's git revision (the trainer) and the model's code (`registry.model_provenance`: for
    a plug-in its distribution's version or a digest of its source). The checkpoint keeps one
    per stretch under "trained_by", so that it says which code trained it."""
    from datetime import UTC, datetime

    from mpbench.core.env import git_revision
    from mpbench.models.registry import model_provenance

    return {
        "after_epoch": after_epoch,
        "started": datetime.now(UTC).isoformat(timespec="seconds"),
        "trainer": git_revision(),
        "model": model_provenance(name),
    }
