"""The Trainer behind `mpbench.train.loop.train`: one training as short steps over typed state.

`prepare.Run` holds a training's arguments, resolved by `train`. `Trainer(run).fit()` runs
- `setup`: the model (seeded), the `--init` start, this process's data, the augmentation
  layout, the optimiser and plateau schedule, the meta the checkpoint records (the three from
  `mpbench.train.prepare`), and a killed run's state when resuming (`restore`);
- `epoch` after epoch: `train_epoch` (its batches' `piece`s), `validate`, `keep_if_best` (which
  writes the checkpoint), `stop_rule`, `save_state` (the resume state);
- `finish`: the best weights back in the module and the final checkpoint with the whole history.
What the epochs have done is `Progress` (restored on resume). Every draw from the random
generators and every collective runs in one fixed order, the same in every process, so a run
is deterministic and a resumed one ends with the uninterrupted run's checkpoint bit for bit.
`mpbench.train.loop`'s docstring says what training does, processes included.
"""

from __future__ import annotations

import contextlib
import copy
import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from mpbench.core.device import place
from mpbench.core.errors import MpbenchError
from mpbench.models.checkpoint import (
    SEEN,
    jsonable,
    save_with_model,
    without_weights,
    write_sidecar,
)
from mpbench.train import augment as aug
from mpbench.train import prepare, resume
from mpbench.train.build import make_model
from mpbench.train.loss import loss_of
from mpbench.train.stopping import epochs_since_best
from mpbench.train.validate import evaluate, on_device, select_k

#: The loss terms averaged over each epoch's training scenes, in the history.
TERMS = ("loss", "nll", "ce", "ade", "fde")


@dataclass
class Progress:
    """What the epochs have done: one history row each, the best epoch ({"epoch", "val"}) and
    its weights, and the next epoch to run."""

    history: list[dict] = field(default_factory=list)
    best: dict | None = None
    best_state: dict | None = None
    first: int = 1


class Trainer:
    """One training of `run`: `fit()` is `setup`, `epoch`s until the stop rule or the cap,
    and `finish`. Process 0 (`lead`) alone validates, writes files and says progress."""

    model: object  #: the registry's torch model (`mpbench.models.base.TorchModel`)
    module: torch.nn.Module  #: its module, trained in place
    net: torch.nn.Module  #: the module, or its DistributedDataParallel copy under torchrun
    opt: torch.optim.Adam
    plateau: torch.optim.lr_scheduler.ReduceLROnPlateau
    data: prepare.TrainData
    layout: aug.Layout | None  #: None: no augmentations
    meta: dict  #: what the checkpoint records besides the best epoch and the history
    loss: object  #: `loss_of(model)`: the single-agent loss, or the joint one
    ident: dict  #: what a resumed run must share (`resume.identity`)
    started_from: dict  #: what the checkpoint records of `--init` ({} without)

    def __init__(self, run: prepare.Run) -> None:
        self.run = run
        self.s = run.settings  # `setup` may drop p_rotate (the model's own recipe)
        self.lead = run.group.rank == 0
        self.progress = Progress()
        self.finished_before = False  #: `--resume` found the training finished: nothing to write

    def fit(self) -> dict:
        """Train; the sidecar's contents, with "seconds" and "out"."""
        start = time.perf_counter()
        self.setup()
        for epoch in range(self.progress.first, self.s.epochs + 1):
            if self.epoch(epoch):
                break
        return self.finish(start)

    # --- setup ---------------------------------------------------------------------------------
    def setup(self) -> None:
        """The model, the data, the optimiser, the meta, and a killed run's state if resuming."""
        self.model = self.make_model()
        self.started_from = prepare.init_weights(self.run, self.model)
        self.loss = loss_of(self.model)
        select_k(self.model.modes, self.run.task, self.run.select_ks)  # a bad --k: before data
        self.data = prepare.load_data(self.run, self.model, self.lead)
        self.layout = self.augment_layout()
        self.make_optimizer()
        self.meta = prepare.describe(self.run, self.data, self.layout, self.s, self.started_from)
        self.meta["trained_by"] = [prepare.stretch(self.run.name, 0)]
        self.ident = resume.identity(self.run.name, self.model.config, self.meta)
        if self.run.resume:
            self.restore()

    def make_model(self):
        """The model's registering modules imported, the generators seeded, the model made."""
        from mpbench.models.registry import import_models

        import_models(list(self.run.imports))
        torch.manual_seed(self.s.seed)
        np.random.seed(self.s.seed)  # noqa: NPY002 (for models that draw from the global generator)
        return make_model(self.run.name, self.run.task, self.run.model_args)

    def augment_layout(self) -> aug.Layout | None:
        """The model's input layout for the augmentations (None: off); a model that refuses
        quarter turns trains with p_rotate 0, recorded in the settings."""
        layout = aug.layout_of(self.model, self.data.train.inputs[0]) if self.s.augment else None
        if layout is not None and not layout.quarter_turns:
            self.s = replace(self.s, p_rotate=0.0)  # the model's own recipe, recorded
        return layout

    def make_optimizer(self) -> None:
        """The model on its device in train mode, its DistributedDataParallel copy under
        torchrun, Adam and the plateau schedule."""
        r, s = self.run, self.s
        place(self.model, r.device, r.name)
        self.module = self.model.module
        self.module.train()
        self.net = self.module
        if r.group.world > 1:
            from torch.nn.parallel import DistributedDataParallel

            ids = None if r.device is None else [r.device.index]
            self.net = DistributedDataParallel(self.module, device_ids=ids)
        trained = [p for p in self.module.parameters() if p.requires_grad]
        self.opt = torch.optim.Adam(trained, lr=s.lr, weight_decay=s.weight_decay)
        self.plateau = torch.optim.lr_scheduler.ReduceLROnPlateau(
            self.opt, mode="min", factor=s.plateau_factor, patience=s.plateau_patience
        )

    def restore(self) -> None:
        """Go on from the state a killed run of the same identity left (process 0 reads it, all
        take it); nothing if there is none."""
        from mpbench.core.log import say

        path = resume.state_path(self.run.out)
        group = self.run.group
        state = group.from_zero(resume.load(path, self.ident) if self.lead else None)
        if state is None:
            done = group.from_zero(resume.finished(self.run.out, self.ident) if self.lead else None)
            if done is not None:
                self.take_finished(done)
            return
        resume.restore_random(state)
        self.module.load_state_dict(state.module)
        self.opt.load_state_dict(state.optimizer)
        self.plateau.load_state_dict(state.plateau)
        p = self.progress
        p.history, p.best, p.best_state = state.history, state.best, state.best_state
        p.first = state.epoch + 1
        self.meta["resumed_after"] = [*state.resumed_after, state.epoch]
        this = {**self.meta["trained_by"][-1], "after_epoch": state.epoch}  # made by setup
        self.meta["trained_by"] = [*state.trained_by, this]
        if self.lead:
            say(f"{self.run.name}: resumed after epoch {state.epoch}")
        if state.stopped:  # it had decided to stop; only the final write was missing
            self.meta["stopped"], p.first = state.stopped, self.s.epochs + 1

    def take_finished(self, ckpt: dict) -> None:
        """Take the finished checkpoint `ckpt` of this run as the result: no epoch is trained,
        and `finish` leaves the file as it is (its meta, "trained_by" included, is the result's)."""
        from mpbench.core.log import say

        p = self.progress
        p.history, p.best_state = ckpt["history"], ckpt["state_dict"]
        p.best = {"epoch": ckpt["epoch"], "val": ckpt["val"]}
        p.first = self.s.epochs + 1
        kept = ("state_dict", SEEN, "history", "epoch", "val", "model", "config")
        self.meta = {k: v for k, v in ckpt.items() if k not in kept}
        self.finished_before = True
        if self.lead:
            say(f"{self.run.name}: {self.run.out} is already trained; nothing to resume")

    # --- one epoch -----------------------------------------------------------------------------
    def epoch(self, epoch: int) -> bool:
        """Train `epoch`, validate, keep it if best, save the resume state; True: stop now."""
        from mpbench.core.log import say

        t0 = time.perf_counter()
        train = self.train_epoch(epoch)
        train_s = time.perf_counter() - t0
        t1 = time.perf_counter()
        val = self.validate()
        self.plateau.step(val["value"])
        row = {
            "epoch": epoch,
            "lr": self.opt.param_groups[0]["lr"],
            "train": train,
            "val": val,
            "train_seconds": train_s,
            "val_seconds": time.perf_counter() - t1,
        }
        self.progress.history.append(row)
        improved = self.keep_if_best(epoch, val)
        if self.lead:
            mark = " (best)" if improved else ""
            say(
                f"{self.run.name} epoch {epoch}/{self.s.epochs}: loss {train['loss']:.3f}, val "
                f"{val['select']} {val['value']:.3f}{mark}, {train_s:.1f} s"
            )
        stop = self.stop_rule(epoch, val)
        if self.lead:
            self.save_state(epoch)
        return stop

    def train_epoch(self, epoch: int) -> dict:
        """One step per global batch over this process's pieces of it; the TERMS averaged over
        the epoch's scenes of every process."""
        from tqdm import tqdm

        r, s, shards = self.run, self.s, self.data.shards
        sums = np.zeros(len(TERMS) + 1)  # scenes, then TERMS (scene-weighted sums)
        bar = tqdm(
            shards.epoch(s.seed, epoch, r.group.rank),
            total=shards.steps,
            desc=f"{r.name} {epoch}/{s.epochs}",
            unit="batch",
            leave=False,
            disable=True if not (r.progress and self.lead) else None,
        )
        for n_global, pieces in bar:
            self.opt.zero_grad(set_to_none=True)
            for j, idx in enumerate(pieces):
                # gradients are exchanged after the last piece only
                sync = j == len(pieces) - 1 or r.group.world == 1
                parts = self.piece(epoch, idx, n_global, sync)
                sums += len(idx) * np.array([1.0, *(parts[t] for t in TERMS)])
            self.opt.step()
            bar.set_postfix(loss=f"{parts['loss']:.3f}")
        bar.close()
        n, *terms = r.group.sum(sums.tolist())
        return dict(zip(TERMS, np.divide(terms, n).tolist(), strict=True))

    def piece(self, epoch: int, idx: np.ndarray, n_global: int, sync: bool) -> dict:
        """Forward and backward of scenes `idx`, one piece of a global batch of `n_global`: its
        loss scaled by its share (W * n_piece / n_global, so that the averaged gradient is that
        of the mean loss over the global batch); gradients exchanged only if `sync`. The loss
        terms; MpbenchError if the loss is not finite."""
        r = self.run
        inputs, target = self.batch(epoch, idx)
        with contextlib.nullcontext() if sync else self.net.no_sync():
            trajs, logits = _check_output(self.net(*inputs), len(idx), self.model.modes, r.name)
            total, parts = self.loss(trajs, logits, target, self.s)
            if not math.isfinite(parts["loss"]):
                raise MpbenchError(
                    f"{r.name}: the loss is {parts['loss']} at epoch {epoch}; try a lower --lr"
                )
            (total * (len(idx) * r.group.world / n_global)).backward()
        return parts

    def batch(self, epoch: int, idx: np.ndarray) -> tuple[tuple, torch.Tensor]:
        """Scenes `idx` of this process's train shard, each augmented by its draws for
        `epoch` (from seed, epoch and scene), on the device."""
        tr, layout, s = self.data.train, self.layout, self.s
        inputs, target = tr.batch(idx)
        if layout is not None:
            draws = [aug.draw(tr.scene(i), layout, s, [s.seed, epoch, int(i)]) for i in idx]
            inputs, target = aug.apply(inputs, target, layout, _collate_draws(draws))
        device = self.run.device
        inputs, (target,) = on_device(inputs, device), on_device((target,), device)
        return inputs, target

    def validate(self) -> dict:
        """Process 0's metrics on val (`evaluate`), on every process (the schedule must agree)."""
        r, split = self.run, self.data.val
        args = (self.model.modes, r.task, r.device, r.select_ks, self.s.select_metric)
        val = evaluate(self.module, split, *args) if self.lead else None
        return r.group.from_zero(val)

    def keep_if_best(self, epoch: int, val: dict) -> bool:
        """Keep `epoch` as the best if its val metric is lower than the best's (the first always
        is), its weights copied and the checkpoint written; True if it was."""
        p = self.progress
        improved = p.best is None or val["value"] < p.best["val"]["value"]
        if improved:
            p.best = {"epoch": epoch, "val": val}
            p.best_state = copy.deepcopy(self.module.state_dict())
            if self.lead:
                self.save_checkpoint()
        return improved

    def stop_rule(self, epoch: int, val: dict) -> bool:
        """Stop when neither the raw nor the smoothed val value has improved for `patience`
        epochs (None: never; the rule of `mpbench.train.stopping`), said in meta["stopped"]."""
        s = self.s
        if s.patience is None:
            return False
        values = [row["val"]["value"] for row in self.progress.history]
        stop = epochs_since_best(values, s.stop_smoothing) >= s.patience
        if stop:
            smooth = f", raw or smoothed (weight {s.stop_smoothing:g})," if s.stop_smoothing else ""
            self.meta["stopped"] = (
                f"early: no better val {val['select']}{smooth} in {s.patience} epochs"
            )
        return stop

    # --- saving --------------------------------------------------------------------------------
    def save_checkpoint(self) -> None:
        """Write the module's weights (the best: called when they are) with the meta, the best
        epoch and the history so far, the digests of the scenes seen, and the sidecar."""
        p = self.progress
        # plain types only: the file must load with weights_only=True
        extra = jsonable({**self.meta, **p.best, "history": p.history})
        save_with_model(self.model, self.run.out, {**extra, SEEN: self.data.seen})
        sidecar = {"model": self.model.name, "config": self.model.config, **without_weights(extra)}
        write_sidecar(self.run.out, sidecar)

    def save_state(self, epoch: int) -> None:
        """Write the resume state after `epoch` (`mpbench.train.resume`)."""
        p, meta = self.progress, self.meta
        state = resume.LoopState(
            epoch, self.module.state_dict(), self.opt.state_dict(), self.plateau.state_dict(),
            p.history, p.best, p.best_state, meta.get("stopped"), meta.get("resumed_after", []),
            meta["trained_by"],
        )  # fmt: skip
        resume.save(resume.state_path(self.run.out), state, self.ident)

    def finish(self, start: float) -> dict:
        """The best weights back in the module, the final checkpoint with the whole history
        (and the resume state removed); the sidecar's contents, "seconds" since `start`, "out"."""
        from mpbench.core.log import say

        r, p, meta = self.run, self.progress, self.meta
        meta.setdefault("stopped", f"at the epoch cap ({self.s.epochs})")
        if self.lead:
            say(f"{r.name}: stopped {meta['stopped']}; kept epoch {p.best['epoch']}")
        self.module.load_state_dict(p.best_state)
        info = {"model": r.name, "config": self.model.config, **meta, **p.best,
                "history": p.history}  # fmt: skip
        if self.lead and not self.finished_before:  # the best weights, with the whole history
            self.save_checkpoint()
            resume.state_path(r.out).unlink(missing_ok=True)
        info["seconds"] = time.perf_counter() - start
        info["out"] = str(r.out)
        return info


def _check_output(out, b: int, modes: int, name: str):
    """The module's (trajectories, logits) for `b` scenes; MpbenchError if it gave other."""
    if not (isinstance(out, tuple | list) and len(out) == 2):
        raise MpbenchError(f"model {name!r}: module must return (trajectories, logits)")
    trajs, logits = out
    if tuple(trajs.shape[:2]) != (b, modes) or tuple(logits.shape) != (b, modes):
        raise MpbenchError(
            f"model {name!r}: module gave trajectories {tuple(trajs.shape)} and logits "
            f"{tuple(logits.shape)} for {b} scenes of {modes} modes"
        )
    return trajs, logits


def _collate_draws(draws: list[dict]) -> dict:
    """Per-scene augmentation draws as one dict of batched tensors."""
    from mpbench.train.data import collate

    keys = list(draws[0])
    return dict(zip(keys, collate([tuple(d[k] for k in keys) for d in draws]), strict=True))
