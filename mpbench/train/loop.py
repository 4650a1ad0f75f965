"""`mpbench train`: the loop, validation, the best checkpoint, and data-parallel processes.

`train` resolves its arguments (task, device, settings, the process group) into a
`mpbench.train.prepare.Run` and runs a `Trainer` on it, whose steps are setup, one epoch,
validate (`mpbench.train.validate`), the stop rule and save (`mpbench.train.trainer`).

A model is trained for a task (`mpbench.core.task.Task`; default: the source's own): it is created
for it, the scenes are loaded for it (`LoadOptions.task`) and must have its `horizon` future steps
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
and val scenes as `mpbench.data.evalset.load_eval_set` gives them (the encoding reads only its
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

from dataclasses import replace
from pathlib import Path

import torch

from mpbench.core.task import Task, resolve_task
from mpbench.run.distributed import Group
from mpbench.train.prepare import Run
from mpbench.train.settings import TrainSettings
from mpbench.train.trainer import Trainer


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
    ks: tuple[int, ...] | None = None,
    init: Path | None = None,
) -> dict:
    """Train `model_name` for `task` (a Task or its spec; None: that of `load_options`, else
    the source's own) on the train split of `data`, validate on val after every epoch, keep the
    best epoch on val (lowest minFDE at K=6, FDE for one mode) at `out`, its JSON sidecar
    beside. Returns the sidecar's contents. `device`: where the model trains (a torch.device
    or its name, resolved by `mpbench.core.device.resolve_device`; None: the CPU). `model_args`:
    keyword arguments of the model's factory (its hyper-parameters; the checkpoint's config
    records them). `resume`: go on from the state a killed run of the same arguments left
    (`mpbench.train.resume`), if there is one. `ks`: the `--k` given, whose largest K up to the
    model's modes selects the epoch (None: min(task.k_multi, modes)). `init`: a checkpoint of
    the same model and task whose weights the training starts from (`mpbench.train.init`; with
    `settings.train_only`, only those parameters train)."""
    from mpbench.core.device import is_cuda, resolve_device
    from mpbench.data.bulk import LoadOptions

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
        run = Run(
            name=model_name, data=data, map_spec=map_spec, out=Path(out), settings=s,
            imports=imports, load_options=load_options, progress=progress, group=group,
            task=task, device=device, model_args=model_args or {}, resume=resume, select_ks=ks,
            init=None if init is None else Path(init),
        )  # fmt: skip
        return Trainer(run).fit()
    finally:
        torch.use_deterministic_algorithms(deterministic)
        torch.set_num_threads(threads)
        group.close()
