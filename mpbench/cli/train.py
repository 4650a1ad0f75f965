"""`mpbench train` (`torchrun -m mpbench train` for data-parallel): a torch model trained on the
train split, the best epoch on val kept as a checkpoint with its sidecar."""

from __future__ import annotations

import argparse
from pathlib import Path

from mpbench.cli.options import (
    add_device_option,
    add_import_option,
    add_k_option,
    add_map_option,
    add_task_option,
    check_out,
    device_of,
    ks_of,
    load_options_of,
    rank_zero,
    task_of,
)
from mpbench.core.errors import MpbenchError
from mpbench.train.settings import SELECT_METRICS, TrainSettings

#: The recipe's options that are TrainSettings fields of the same name (None: not given).
RECIPE_OPTIONS = (
    "epochs",
    "batch",
    "lr",
    "delta",
    "rank_temperature",
    "alpha",
    "beta",
    "gamma",
    "select_metric",
    "seed",
    "stop_smoothing",
    "p_rotate",
    "p_mirror",
)
DESCRIPTION = (
    "The paper's recipe: loss 0.75 NLL + ADE + 0.5 FDE, Adam, LR halved on "
    "plateaus, dropped points, quarter turns and 0.2 m noise. Validates on val each epoch "
    "and keeps the best at CKPT (with CKPT.json beside it). Under torchrun (gloo), "
    "`torchrun --nproc_per_node=W -m mpbench train MODEL ...` trains data-parallel, the "
    "global batch split across the W processes. With --task av2-multi, a model of joint worlds "
    "(vectornet_joint) trains on the joint loss: ADE + 0.5 FDE of the world of least mean FDE "
    "over the scored agents plus the world scores' cross-entropy, selected on val avgMinFDE@6."
)


def add_arguments(sub) -> None:
    tr = sub.add_parser(
        "train",
        help="train a torch model on the train split; keep the best epoch on val at CKPT",
        description=DESCRIPTION,
    )
    tr.add_argument("model", metavar="MODEL", help="a registered torch model")
    tr.add_argument("--data", default="synthetic", metavar="SOURCE", help="default: synthetic")
    add_map_option(tr)
    tr.add_argument("--out", type=Path, required=True, metavar="CKPT", help="checkpoint file")
    _add_recipe_options(tr)
    _add_schedule_options(tr)
    add_import_option(tr)
    add_device_option(tr, "the model trains")
    add_task_option(tr)
    add_k_option(
        tr,
        "K values, e.g. 1,3,6: the epoch is selected on minFDE at the largest up to the model's "
        "modes (default: K = min(6, modes); FDE for one mode)",
    )
    tr.add_argument("--strict", action="store_true", help="stop at the first bad file")
    tr.add_argument("--no-cache", action="store_true", help="parse again; neither read nor write")
    tr.add_argument("--cache-dir", type=Path, help="cache folder (as for data info)")
    tr.add_argument("--workers", type=int, help="parser processes (default: all cores)")
    tr.set_defaults(func=main)


def _add_recipe_options(tr: argparse.ArgumentParser) -> None:
    """The training recipe's numbers (defaults from TrainSettings) and the model's own."""
    d = TrainSettings()
    tr.add_argument("--epochs", type=int, help=f"at most this many (default {d.epochs})")
    tr.add_argument(
        "--patience",
        type=int,
        help="stop after N epochs in which neither the val metric nor its moving average "
        f"improved (default {d.patience}; 0: never)",
    )
    tr.add_argument(
        "--stop-smoothing",
        type=float,
        help="weight on the past of the val metric's moving average that --patience also "
        f"counts on (default {d.stop_smoothing:g}; 0: the raw values alone)",
    )
    tr.add_argument("--batch", type=int, help=f"global batch (default {d.batch})")
    tr.add_argument("--lr", type=float, help=f"Adam learning rate (default {d.lr:g})")
    tr.add_argument(
        "--delta",
        type=float,
        help=f"weight of the mode-ranking cross-entropy (default {d.delta:g}; 0: the paper's loss)",
    )
    tr.add_argument(
        "--rank-temperature",
        type=float,
        metavar="T",
        help="the ranking cross-entropy's target: the mode of least FDE (default "
        f"{d.rank_temperature:g}) or, T > 0, softmax(-FDE / T) over the modes (T in metres)",
    )
    tr.add_argument(
        "--alpha",
        type=float,
        help=f"weight of the mixture NLL in the loss (default {d.alpha:g}; 0: no NLL)",
    )
    tr.add_argument(
        "--beta",
        type=float,
        help=f"weight of the best mode's ADE in the loss (default {d.beta:g}; 0: none)",
    )
    tr.add_argument(
        "--gamma",
        type=float,
        help=f"weight of the best mode's FDE in the loss (default {d.gamma:g}; 0: none)",
    )
    tr.add_argument(
        "--select-metric",
        choices=SELECT_METRICS,
        help="the val metric that selects the epoch, steps the plateaus and counts the patience: "
        "minFDE at the model's K (FDE for one mode), or brier-minFDE, which weighs the most "
        f"probable mode's probability in (default {d.select_metric})",
    )
    tr.add_argument("--seed", type=int, help=f"default {d.seed}")
    tr.add_argument(
        "--model-arg",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a hyper-parameter of the model's factory (VALUE read as JSON, else a string); "
        "repeatable; the checkpoint's config records it",
    )


def _add_schedule_options(tr: argparse.ArgumentParser) -> None:
    """How much data, threads, augmentation, resumption and gradient accumulation."""
    tr.add_argument("--max-scenes", type=int, metavar="N", help="only N train scenes")
    tr.add_argument("--max-val-scenes", type=int, metavar="N", help="only N val scenes")
    tr.add_argument("--threads", type=int, metavar="N", help="torch threads per process")
    tr.add_argument("--no-augment", action="store_true", help="no augmentations")
    tr.add_argument(
        "--p-rotate",
        type=float,
        metavar="P",
        help="share of scenes turned by a quarter turn each epoch (default "
        f"{TrainSettings().p_rotate:g}; 0: none; models that refuse turns train with 0)",
    )
    tr.add_argument(
        "--p-mirror",
        type=float,
        metavar="P",
        help="share of scenes mirrored across the focal agent's heading (y -> -y) each epoch "
        f"(default {TrainSettings().p_mirror:g}: none; not the paper's)",
    )
    tr.add_argument(
        "--init",
        type=Path,
        metavar="CKPT",
        help="start from the weights of CKPT, a checkpoint of the same model and task (a "
        "second stage, or fine-tuning); its content digest is recorded",
    )
    tr.add_argument(
        "--train-only",
        action="append",
        default=[],
        metavar="PREFIX",
        help="train only the parameters under PREFIX (a module's dotted path, e.g. score_head); "
        "the rest stays as --init gave it; repeatable",
    )
    tr.add_argument(
        "--resume",
        action="store_true",
        help="go on after the last finished epoch of a killed run of the same arguments "
        "(its state, CKPT's stem + .resume.pt, is written after every epoch); a finished "
        "training of the same arguments is kept as it is; otherwise start afresh",
    )
    tr.add_argument(
        "--micro-batches",
        type=int,
        default=1,
        metavar="M",
        help="run each process's share of a batch in M pieces, gradients accumulated; the train "
        "split is cut into processes x M blocks, so one process with M = W runs what W do "
        "(default 1)",
    )


def main(args: argparse.Namespace) -> int:
    from mpbench.train.memory import prepare_training

    prepare_training(restart=getattr(args, "command_line", False))  # before torch loads
    from mpbench.train import train

    device = device_of(args)
    settings = _settings(args)
    _held = _lock_checkpoint(check_out(args.out, folder=False))  # until this returns
    info = train(
        args.model,
        data=args.data,
        map_spec=args.map,
        out=args.out,
        settings=settings,
        imports=args.imports,
        load_options=load_options_of(args),
        task=task_of(args),
        device=device,
        model_args=_model_args(args.model_arg),
        resume=args.resume,
        ks=ks_of(args),
        init=args.init,
    )
    if rank_zero():  # under torchrun, process 0 speaks
        val = info["val"]
        print(
            f"{info['out']}: task {info['task']['name']}, epoch {info['epoch']} of "
            f"{len(info['history'])}, val "
            f"{val['select']} {val['value']:.4f} ({info['seconds']:.1f} s)"
        )
        _record_regression(info, load_options_of(args))
    return 0


def _settings(args: argparse.Namespace) -> TrainSettings:
    """The TrainSettings of the options given (the defaults for those not given)."""
    given = {k: getattr(args, k) for k in RECIPE_OPTIONS if getattr(args, k) is not None}
    if args.patience is not None:
        given["patience"] = args.patience or None
    return TrainSettings(
        **given,
        max_scenes=args.max_scenes,
        max_val_scenes=args.max_val_scenes,
        num_threads=args.threads,
        micro_batches=args.micro_batches,
        augment=not args.no_augment,
        train_only=tuple(args.train_only),
    )


def _lock_checkpoint(ckpt: Path):
    """A lock on checkpoint `ckpt` (`.CKPT.lock` beside it) for rank 0, which writes it, its
    sidecar and its resume state: two trainings of one CKPT would interleave them. None on
    the other torchrun ranks."""
    from mpbench.core.locks import hold

    if not rank_zero():
        return None
    return hold(ckpt.with_name(f".{ckpt.name}.lock"), f"--out {ckpt}")


def _model_args(items: list[str]) -> dict:
    """`--model-arg KEY=VALUE` items -> {key: value}, VALUE parsed as JSON where it is JSON."""
    import json

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.isidentifier():
            raise MpbenchError(f"--model-arg {item!r}: give KEY=VALUE, KEY a Python name")
        try:
            out[key] = json.loads(value)
        except ValueError:
            out[key] = value
    return out


def _record_regression(info: dict, load_options) -> None:
    """The trained checkpoint's error on the regression set, into its sidecar
    (`mpbench.models.regression`), so that a shipped copy of it is checked by the tests."""
    from mpbench.core.task import Task
    from mpbench.models import regression
    from mpbench.models.registry import create_model

    task = Task.from_json(info["task"])
    model = create_model(info["model"], task=task, checkpoint=Path(info["out"]))
    value = regression.measure(model, regression.regression_scenes(task, load_options))
    regression.record(Path(info["out"]), value)
    print(f"{info['out']}: regression set {value.metric}@{value.k} {value.value:.4f} m, recorded")
