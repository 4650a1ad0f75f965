"""`mpbench train`: the loop, validation, the best checkpoint, and data-parallel processes.

A model is trained for a task (`mpbench.task.Task`; default: the source's own): it is created for
it, the scenes are loaded for it (`LoadOptions.task`) and must have its `horizon` future steps
(a one-line error otherwise), and the checkpoint records it. The epoch kept and the learning
rate's plateaus are decided on the val split only; the test split is never loaded. Training stops
`patience` epochs after the best one (`TrainSettings.patience`), or at the epoch cap; the
checkpoint says which ("stopped").

One process, or W under `torchrun` (RANK / WORLD_SIZE in the environment): then each process
joins a gloo group, builds the same model from the same seed, checks that it loaded the same
train split as process 0 (a one-line error otherwise), and encodes only its own stretch of it
(`mpbench.train.data.Shards`): its pieces of every global batch (batch / W scenes) come from
there. It steps a DistributedDataParallel copy, which averages the gradients. Each process's
loss is scaled by its share of the global batch (W * n_rank / n_global), so that the averaged
gradient is the gradient of the mean loss over the global batch, as in one process. Process 0
validates after every epoch, tells the others the metric (the learning-rate schedule must agree)
and alone writes files.

In memory, each process holds the encodings of its stretch of the train split (about 1 / W of
it, `EncodedSplit`), and process 0 those of val as well; besides, every process holds the train
and val scenes as `mpbench.evalset.load_eval_set` gives them (the encoding reads only its
stretch, one scene at a time).

W processes and one agree to float rounding: the gradient of the global batch is summed in
another order (per shard, then across processes). Adam turns that rounding into steps of up to
the learning rate in weights whose exact gradient is zero (an attention key's bias, a logit bias:
softmax ignores a shift), so weights may differ by ~lr per step there. One process with
`micro_batches = W` holds all W stretches and runs their pieces one after the other,
accumulating the gradients: the same arithmetic as W processes, bit for bit (W a power of two,
same thread count). The batches depend on W x micro_batches (the number of blocks), so changing
micro_batches in one process draws other (equally random) batches.
"""

from __future__ import annotations

import contextlib
import copy
import math
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch

from mpbench.contract import LOGITS, module_outputs_of
from mpbench.device import place
from mpbench.distributed import Group
from mpbench.errors import MpbenchError
from mpbench.task import Task, resolve_task
from mpbench.train import augment as aug
from mpbench.train import resume
from mpbench.train.checkpoint import (
    SEEN,
    jsonable,
    save_with_model,
    without_weights,
    write_sidecar,
)
from mpbench.train.data import EncodedSplit, Shards, check_collation, encode_split
from mpbench.train.loss import loss
from mpbench.train.settings import TrainSettings

VAL_BATCH = 256
#: The loss terms averaged over each epoch's training scenes, in the history.
TERMS = ("loss", "nll", "ce", "ade", "fde")
#: The split that selects the epoch and drives the plateau schedule (recorded as "selected_on").
SELECT_SPLIT = "val"


def _make(name: str, task: Task, model_args: dict):
    from mpbench.registry import create_model, model_info

    model_info(name)  # an unknown name is an error naming close ones
    try:  # fresh weights, not the shipped ones
        model = create_model(name, task=task, pretrained=False, **model_args)
    except MpbenchError:  # a model without the option is no torch model: said below
        if model_args:
            raise
        model = create_model(name, task=task)
    missing = [a for a in ("module", "encode", "config", "modes") if not hasattr(model, a)]
    if missing:
        raise MpbenchError(
            f"model {name!r} is not a torch model (no {', '.join(missing)}): nothing to train"
        )
    if module_outputs_of(model) != LOGITS:
        raise MpbenchError(
            f"model {name!r}: its module returns {module_outputs_of(model)}, and training "
            f"minimises a loss over mode {LOGITS} (the ranking's cross-entropy): return logits"
        )
    return model


def _scenes(data: str, split: str, limit: int | None, load_options, group: Group, task: Task):
    """The scenes of `split` the task can train on (its first `limit`) and its content hash;
    MpbenchError naming --data if none has the task's observed and future steps."""
    from mpbench.evalset import load_eval_set

    if group.rank != 0:
        group.barrier()  # process 0 loads (and caches) first
    try:
        ev = load_eval_set(data, split, load_options, task)
    except MpbenchError as e:
        raise MpbenchError(f"--data {data}: {e}") from None
    finally:
        if group.rank == 0:
            group.barrier()
    scenes = ev.scenes[:limit] if limit else ev.scenes
    return scenes, ev.content_hash


def _on(tensors, device) -> tuple:
    """`tensors` moved to `device` (None: left where they are, the CPU)."""
    return tuple(tensors) if device is None else tuple(t.to(device) for t in tensors)


def evaluate(module, split: EncodedSplit, modes: int, task: Task, device=None) -> dict:
    """Validation metrics in the agent frame (displacements do not depend on it): K=1 (ADE,
    FDE, MR of the most probable mode) and K=min(task.k_multi, modes) if modes > 1, by the
    task's miss threshold and best-mode rule; the batches run on `device` (None: the CPU)."""
    from mpbench.metrics import MetricSettings, mode_top1, score
    from mpbench.models.blocks import skipping_padding

    was = module.training
    module.eval()
    trajs, probs = [], []
    with torch.no_grad(), skipping_padding():  # val batches of 256 scenes are mostly padding
        for i in range(0, len(split), VAL_BATCH):
            inputs, _ = split.batch(np.arange(i, min(i + VAL_BATCH, len(split))))
            t, logits = module(*_on(inputs, device))
            trajs.append(t.double().cpu())
            probs.append(torch.softmax(logits.double(), dim=-1).cpu())
    module.train(was)
    t, p, y = torch.cat(trajs).numpy(), torch.cat(probs).numpy(), split.target.double().numpy()
    rules = MetricSettings(miss_threshold_m=task.miss_threshold_m, min_criterion=task.best_mode)
    k_multi = min(task.k_multi, modes)
    out = {"n": len(split)}
    for k in (1, k_multi) if modes > 1 else (1,):
        s = score(t, p, y, k, rules).summary()
        s.pop("DAC", None)
        out[f"k{k}"] = s
    if modes > 1:
        out["mode_top1"] = mode_top1(t, p, y)
    key = f"k{k_multi}" if modes > 1 else "k1"
    name = "minFDE" if modes > 1 else "FDE"
    out["select"] = f"{name}@{key[1:]}"
    out["value"] = out[key][name]
    return out


def _check_output(out, b: int, modes: int, name: str):
    if not (isinstance(out, tuple | list) and len(out) == 2):
        raise MpbenchError(f"model {name!r}: module must return (trajectories, logits)")
    trajs, logits = out
    if tuple(trajs.shape[:2]) != (b, modes) or tuple(logits.shape) != (b, modes):
        raise MpbenchError(
            f"model {name!r}: module gave trajectories {tuple(trajs.shape)} and logits "
            f"{tuple(logits.shape)} for {b} scenes of {modes} modes"
        )
    return trajs, logits


def _save(model, out: Path, extra: dict, seen: dict) -> None:
    """Write the checkpoint with `extra` and `seen` (the digests of the scenes trained and
    selected on, `SEEN`), and its sidecar."""
    extra = jsonable(extra)  # plain types only: the file must load with weights_only=True
    save_with_model(model, out, {**extra, SEEN: seen})
    write_sidecar(out, {"model": model.name, "config": model.config, **without_weights(extra)})


def _seen(train_scenes, val_scenes) -> dict:
    """The digests of the scenes a training saw, by split, as tensors (`identity.pack`)."""
    from mpbench.data.identity import digests_of, pack

    return {
        split: torch.from_numpy(pack(digests_of(scenes)))
        for split, scenes in (("train", train_scenes), (SELECT_SPLIT, val_scenes))
    }


def train(
    model_name: str,
    data: str = "synthetic",
    map_spec: str = "auto",
    out: Path = Path("model.pt"),
    settings: TrainSettings | None = None,
    imports=(),
    load_options=None,
    progress: bool = True,
    task: Task | str | None = None,
    device=None,
    model_args: dict | None = None,
    resume: bool = False,
) -> dict:
    """Train `model_name` for `task` (a Task or its spec; None: that of `load_options`, else
    the source's own) on the train split of `data`, validate on val after every epoch, keep the
    best epoch on val (lowest minFDE at K=6, FDE for one mode) at `out`, its JSON sidecar
    beside. Returns the sidecar's contents. `device`: where the model trains (a torch.device
    or its name, resolved by `mpbench.device.resolve_device`; None: the CPU). `model_args`:
    keyword arguments of the model's factory (its hyper-parameters; the checkpoint's config
    records them). `resume`: go on from the state a killed run of the same arguments left
    (`mpbench.train.resume`), if there is one."""
    from mpbench.data.bulk import LoadOptions
    from mpbench.device import is_cuda, resolve_device

    device = resolve_device(str(device)) if device is not None else None
    device = device if is_cuda(device) else None  # the CPU: tensors stay as they are

    s = settings or TrainSettings()
    task = resolve_task(task if task is not None else getattr(load_options, "task", None), data)
    load_options = replace(load_options or LoadOptions(), task=task)
    group = Group()
    deterministic = torch.are_deterministic_algorithms_enabled()
    threads = torch.get_num_threads()
    try:
        torch.use_deterministic_algorithms(True, warn_only=True)
        if s.num_threads:
            torch.set_num_threads(s.num_threads)
        return _train(
            model_name, data, map_spec, Path(out), s, imports, load_options, progress, group, task,
            device, model_args or {}, resume,
        )  # fmt: skip
    finally:
        torch.use_deterministic_algorithms(deterministic)
        torch.set_num_threads(threads)
        group.close()


def _train(
    name,
    data,
    map_spec,
    out,
    s,
    imports,
    load_options,
    progress,
    group,
    task,
    device,
    model_args,
    resuming,
) -> dict:
    from tqdm import tqdm

    import mpbench
    from mpbench.data.identity import check_disjoint
    from mpbench.log import say
    from mpbench.maps.provider import open_maps
    from mpbench.registry import import_models

    start = time.perf_counter()
    lead = group.rank == 0
    import_models(list(imports))
    torch.manual_seed(s.seed)
    np.random.seed(s.seed)  # noqa: NPY002 (for models that draw from the global generator)
    model = _make(name, task, model_args)
    train_scenes, data_hash = _scenes(data, "train", s.max_scenes, load_options, group, task)
    val_scenes, val_hash = _scenes(data, SELECT_SPLIT, s.max_val_scenes, load_options, group, task)
    group.agree((len(train_scenes), data_hash), "the train split (scenes, content hash)")
    check_disjoint(train_scenes, f"split train of {data}", val_scenes, f"split {SELECT_SPLIT}")
    seen = _seen(train_scenes, val_scenes)
    shards = Shards(len(train_scenes), s.batch, group.world, s.micro_batches)
    held = shards.held(group.rank)
    maps = open_maps(map_spec)
    t_enc = time.perf_counter()
    own = train_scenes[held]  # a view: a Dataset or list slice
    check_collation(model, own, maps)
    tr = encode_split(model, own, maps, "train", progress and lead, held.start)
    va = encode_split(model, val_scenes, maps, "val", progress and lead) if lead else None
    encode_s = time.perf_counter() - t_enc
    layout = aug.layout_of(model, tr.inputs[0]) if s.augment else None
    if layout is not None and not layout.quarter_turns:
        s = replace(s, p_rotate=0.0)  # the model's own recipe, recorded in the sidecar

    place(model, device, name)
    module = model.module
    module.train()
    net = module
    if group.world > 1:
        from torch.nn.parallel import DistributedDataParallel

        ids = None if device is None else [device.index]
        net = DistributedDataParallel(module, device_ids=ids)
    opt = torch.optim.Adam(module.parameters(), lr=s.lr, weight_decay=s.weight_decay)
    plateau = torch.optim.lr_scheduler.ReduceLROnPlateau(
        opt, mode="min", factor=s.plateau_factor, patience=s.plateau_patience
    )
    meta = {
        "task": task.to_json(),
        "selected_on": SELECT_SPLIT,
        "data": data,
        "data_hash": data_hash,
        "val_hash": val_hash,
        "map": map_spec,
        "train_scenes": shards.n,
        "val_scenes": len(val_scenes),
        "world_size": group.world,
        **({"device": str(device)} if device is not None else {}),
        "encode_seconds": encode_s,
        "augment": "off" if layout is None else repr(layout),
        "settings": asdict(s),
        "mpbench_version": mpbench.__version__,
        "torch_version": str(torch.__version__),
    }
    history, best, best_state, first = [], None, None, 1
    ident, resumed = resume.identity(name, model.config, meta), None
    if resuming:
        resumed = group.from_zero(resume.load(resume.state_path(out), ident) if lead else None)
    if resumed is not None:
        resume.restore_random(resumed)
        module.load_state_dict(resumed.module)
        opt.load_state_dict(resumed.optimizer)
        plateau.load_state_dict(resumed.plateau)
        history, best, best_state = resumed.history, resumed.best, resumed.best_state
        first = resumed.epoch + 1
        meta["resumed_after"] = [*resumed.resumed_after, resumed.epoch]
        if lead:
            say(f"{name}: resumed after epoch {resumed.epoch}")
        if resumed.stopped:  # it had decided to stop; only the final write was missing
            meta["stopped"], first = resumed.stopped, s.epochs + 1
    for epoch in range(first, s.epochs + 1):
        t0 = time.perf_counter()
        sums = np.zeros(len(TERMS) + 1)  # scenes, then TERMS (scene-weighted sums)
        bar = tqdm(
            shards.epoch(s.seed, epoch, group.rank),
            total=shards.steps,
            desc=f"{name} {epoch}/{s.epochs}",
            unit="batch",
            leave=False,
            disable=True if not (progress and lead) else None,
        )
        for n_global, pieces in bar:
            opt.zero_grad(set_to_none=True)
            for j, idx in enumerate(pieces):
                inputs, target = tr.batch(idx)
                if layout is not None:
                    draws = [aug.draw(tr.scene(i), layout, s, [s.seed, epoch, int(i)])
                             for i in idx]  # fmt: skip
                    inputs, target = aug.apply(inputs, target, layout, _collate_draws(draws))
                inputs, (target,) = _on(inputs, device), _on((target,), device)
                # gradients are exchanged after the last piece only
                sync = j == len(pieces) - 1 or group.world == 1
                with contextlib.nullcontext() if sync else net.no_sync():
                    trajs, logits = _check_output(net(*inputs), len(idx), model.modes, name)
                    total, parts = loss(trajs, logits, target, s)
                    if not math.isfinite(parts["loss"]):
                        raise MpbenchError(
                            f"{name}: the loss is {parts['loss']} at epoch {epoch}; try a "
                            "lower --lr"
                        )
                    (total * (len(idx) * group.world / n_global)).backward()
                sums += len(idx) * np.array([1.0, *(parts[t] for t in TERMS)])
            opt.step()
            bar.set_postfix(loss=f"{parts['loss']:.3f}")
        bar.close()
        n, *terms = group.sum(sums.tolist())
        train_s = time.perf_counter() - t0
        t1 = time.perf_counter()
        val = evaluate(module, va, model.modes, task, device) if lead else None
        val = group.from_zero(val)
        plateau.step(val["value"])
        row = {
            "epoch": epoch,
            "lr": opt.param_groups[0]["lr"],
            "train": dict(zip(TERMS, np.divide(terms, n).tolist(), strict=True)),
            "val": val,
            "train_seconds": train_s,
            "val_seconds": time.perf_counter() - t1,
        }
        history.append(row)
        improved = best is None or val["value"] < best["val"]["value"]
        if improved:
            best = {"epoch": epoch, "val": val}
            best_state = copy.deepcopy(module.state_dict())
            if lead:
                _save(model, out, {**meta, **best, "history": history}, seen)
        if lead:
            mark = " (best)" if improved else ""
            say(
                f"{name} epoch {epoch}/{s.epochs}: loss {row['train']['loss']:.3f}, val "
                f"{val['select']} {val['value']:.3f}{mark}, {train_s:.1f} s"
            )
        stop = s.patience is not None and epoch - best["epoch"] >= s.patience
        if stop:
            meta["stopped"] = f"early: no better val {val['select']} in {s.patience} epochs"
        if lead:
            state = resume.LoopState(
                epoch, module.state_dict(), opt.state_dict(), plateau.state_dict(), history,
                best, best_state, meta.get("stopped"), meta.get("resumed_after", []),
            )  # fmt: skip
            resume.save(resume.state_path(out), state, ident)
        if stop:
            break
    meta.setdefault("stopped", f"at the epoch cap ({s.epochs})")
    if lead:
        say(f"{name}: stopped {meta['stopped']}; kept epoch {best['epoch']}")
    module.load_state_dict(best_state)
    info = {"model": name, "config": model.config, **meta, **best, "history": history}
    if lead:  # the best weights again, now with the whole history
        _save(model, out, {**meta, **best, "history": history}, seen)
        resume.state_path(out).unlink(missing_ok=True)
    info["seconds"] = time.perf_counter() - start
    info["out"] = str(out)
    return info


def _collate_draws(draws: list[dict]) -> dict:
    from mpbench.train.data import collate

    keys = list(draws[0])
    return dict(zip(keys, collate([tuple(d[k] for k in keys) for d in draws]), strict=True))
