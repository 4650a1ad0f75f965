"""`mpbench train --init CKPT [--train-only PREFIX ...]`: start from a trained checkpoint's
weights, and train only some of them.

For a second stage on a trained model (the Set Transformer's ranking stage, `--init CKPT
--train-only score_head --alpha 0 --beta 0 --gamma 0 --select-metric brier-minFDE`: only the
score head moves, on the ranking loss alone) or for fine-tuning on other data. Every parameter
and buffer of the module is taken from CKPT, a checkpoint of the same model for the same task;
one under a `--train-only` prefix may be absent there or of another shape (a head of another
configuration) and then starts from its fresh initialisation. With `--train-only`, every
parameter outside its prefixes is frozen (no gradient, outside the optimiser). The checkpoint
records CKPT's content digest (`init`), which a resumed run must share, and the path it was
given as (`init_from`): identity by content, not by how the path is spelled.
"""

from __future__ import annotations

from pathlib import Path

from torch import nn

from mpbench.core.errors import MpbenchError
from mpbench.core.task import Task


def under(name: str, prefixes) -> bool:
    """Whether parameter `name` is one of `prefixes` or inside one (a module's dotted path)."""
    return any(name == p or name.startswith(f"{p}.") for p in prefixes)


def check_prefixes(module: nn.Module, prefixes, model_name: str) -> None:
    """MpbenchError naming the prefix if one of `prefixes` names no parameter of `module`."""
    names = [n for n, _ in module.named_parameters()]
    for p in prefixes:
        if not any(under(n, [p]) for n in names):
            tops = sorted({n.split(".")[0] for n in names})
            raise MpbenchError(
                f"--train-only {p}: model {model_name!r} has no parameter there "
                f"(its modules: {', '.join(tops)})"
            )


def freeze_outside(module: nn.Module, prefixes) -> int:
    """Freeze every parameter of `module` outside `prefixes` (none if there are no prefixes;
    one the model froze itself stays frozen); the number of values left to train."""
    n = 0
    for name, p in module.named_parameters():
        if prefixes and not under(name, prefixes):
            p.requires_grad_(False)
        n += p.numel() if p.requires_grad else 0
    return n


def start_from(module: nn.Module, model_name: str, task: Task, path: Path, prefixes) -> dict:
    """Load checkpoint `path`'s weights into `module` (the rules above); what the checkpoint of
    this run records of it: {"init": digest, "init_from": path, "init_epoch": its kept epoch}."""
    from mpbench.data.files import digest_file
    from mpbench.models.checkpoint import read_checkpoint

    path = Path(path)
    try:
        ckpt = read_checkpoint(path)
    except MpbenchError as e:
        raise MpbenchError(f"--init: {e}") from None
    if ckpt.get("model") != model_name:
        raise MpbenchError(
            f"--init {path}: a checkpoint of model {ckpt.get('model')!r}, not {model_name!r}"
        )
    theirs = ckpt.get("task") or {}
    if theirs.get("name") is not None and Task.from_json(theirs) != task:
        raise MpbenchError(
            f"--init {path}: trained for task {theirs.get('name')!r}, this run is for {task.name!r}"
        )
    given, own = ckpt["state_dict"], module.state_dict()
    taken = {}
    for name, value in own.items():
        if name in given and tuple(given[name].shape) == tuple(value.shape):
            taken[name] = given[name]
        elif not under(name, prefixes):
            why = "absent" if name not in given else f"of shape {tuple(given[name].shape)}"
            raise MpbenchError(
                f"--init {path}: {name} is {why} there (shape {tuple(value.shape)} here) and "
                "not under --train-only, so it would stay untrained"
            )
    module.load_state_dict({**own, **taken})
    return {"init": digest_file(path), "init_from": str(path), "init_epoch": ckpt.get("epoch")}
