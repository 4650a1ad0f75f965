"""The commands of `mpbench`: each turns parsed arguments into one call of the package.

Commands that need no model (`--help`, `data info`) must not import torch: imports of heavy
modules live inside the command functions.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from mpbench.errors import MpbenchError

DEFAULT_OUT = Path("runs/latest")
QUICK_OUT = Path("runs/quick")  #: quick timings never share a folder with full ones


def _task(args: argparse.Namespace):
    """The `--task` given (a Task), or None for the source's own."""
    from mpbench.task import parse_task

    spec = getattr(args, "task", None)
    return parse_task(spec) if spec is not None else None


def _source_task(args: argparse.Namespace):
    """The task of a command on `--data`: `--task`, else the source's own."""
    from mpbench.task import resolve_task

    return resolve_task(_task(args), args.data)


def _check_out(path: Path, folder: bool) -> Path:
    """`--out` checked before any work: a folder (`run`, `score`, `data export`) must not be a
    file, a file (`predict`, `train`) not a folder, and nothing above it a file; else one line
    naming it (rather than a FileExistsError once the work is done)."""
    above = next((p for p in path.parents if p.exists()), None)
    if above is not None and not above.is_dir():
        raise MpbenchError(f"--out {path}: {above} is a file, not a folder")
    if folder and path.exists() and not path.is_dir():
        raise MpbenchError(f"--out {path}: is a file, not a folder")
    if not folder and path.is_dir():
        raise MpbenchError(f"--out {path}: is a folder, not a file")
    return path


def _run_folder(path: Path) -> Path:
    """`--out` of `run` and `score`: a folder, that no other process is writing (refused here,
    before the data loads; `RunFile.open` takes the lock). Torchrun ranks but 0 only read it."""
    from mpbench.locks import check_run_folder_free

    _check_out(path, folder=True)
    if _rank_zero():
        check_run_folder_free(path)
    return path


def _rank_zero() -> bool:
    """Whether this is the process that writes (rank 0 under torchrun, else the only one)."""
    return os.environ.get("RANK", "0") == "0"


def _load_options(args: argparse.Namespace):
    from mpbench.data.bulk import LoadOptions

    if args.workers is not None and args.workers < 1:
        raise MpbenchError(f"--workers {args.workers}: must be at least 1")
    return LoadOptions(
        strict=args.strict,
        cache=not args.no_cache,
        cache_dir=args.cache_dir,
        workers=args.workers,
        task=_task(args),
    )


def cmd_data_info(args: argparse.Namespace) -> int:
    from mpbench.data.info import data_info

    print(data_info(args.source, args.split, _load_options(args), args.map, args.against))
    return 0


def cmd_data_export(args: argparse.Namespace) -> int:
    from mpbench.data.synthetic.exports import export_scenes

    out = _check_out(args.out, folder=True)
    print(export_scenes(args.source, args.split, _load_options(args), out, args.format))
    return 0


def _cache_root(args: argparse.Namespace) -> Path:
    from mpbench.data.cache import default_cache_dir

    return args.cache_dir or default_cache_dir()


def cmd_cache_list(args: argparse.Namespace) -> int:
    from mpbench.data.housekeeping import render_list

    print(render_list(_cache_root(args)))
    return 0


def cmd_cache_prune(args: argparse.Namespace) -> int:
    from mpbench.data.housekeeping import prune

    print(prune(_cache_root(args), args.older_than, args.max_size, args.dry_run))
    return 0


def _metric_settings(args: argparse.Namespace):
    """The task's metric settings (`--task`, else the source's own), with `--miss-threshold` and
    `--min-criterion` where given."""
    from mpbench.metrics import MetricSettings

    given = {"miss_threshold_m": args.miss_threshold, "min_criterion": args.min_criterion}
    given = {k: v for k, v in given.items() if v is not None}
    try:
        return MetricSettings.for_task(_source_task(args), **given)
    except ValueError as e:
        raise MpbenchError(f"--miss-threshold / --min-criterion: {e}") from None


def _device(args: argparse.Namespace):
    """The `--device` given, resolved (a one-line MpbenchError where it is absent here)."""
    from mpbench.device import resolve_device

    return resolve_device(args.device, "--device")


def cmd_run(args: argparse.Namespace) -> int:
    if args.batch < 1:
        raise MpbenchError(f"--batch {args.batch}: must be at least 1")
    from mpbench.profile.settings import CostSettings
    from mpbench.report.outputs import write_outputs
    from mpbench.suites import run_suites

    device = _device(args)
    out = _run_folder(args.out or (QUICK_OUT if args.quick else DEFAULT_OUT))
    if args.family:
        from mpbench.registry import import_models

        import_models(args.imports)  # a plug-in's family is known once imported
    run = run_suites(
        None if args.all else (args.model or family_models(args.family)),
        suites=args.suite,
        data=args.data,
        map_spec=args.map,
        split=args.split,
        out=out,
        settings=_metric_settings(args),
        imports=args.imports,
        checkpoints=args.checkpoints,
        load_options=_load_options(args),
        quick=args.quick,
        train=args.train,
        cost=CostSettings.of(args.quick, device=str(device), runtimes=args.runtime),
        runtimes=args.runtime,
        workers=args.workers or 1,
        batch=args.batch,
        redo=args.redo,
    )
    if run.read_only:  # a torchrun rank other than 0: rank 0 writes the tables
        return 0
    print(write_outputs(run), end="")
    return 1 if run.errors else 0


def family_models(family: str) -> list[str]:
    """The registered models of `family` (`run --family`); a one-line error if none."""
    from mpbench.registry import FAMILIES, list_models

    if family not in FAMILIES:
        raise MpbenchError(f"--family {family!r}: choose one of {', '.join(FAMILIES)}")
    names = list_models(family=family)
    if not names:
        raise MpbenchError(f"--family {family}: no registered model of that family")
    return names


def cmd_profile(args: argparse.Namespace) -> int:
    from mpbench.profile.counting.table import profile_table
    from mpbench.registry import import_models

    device = _device(args)
    import_models(args.imports)
    if any(n < 1 for n in args.agents):
        raise MpbenchError(f"--agents {args.agents}: agent counts must be at least 1")
    print(profile_table(args.model, args.agents, task=_task(args)), end="")
    if device.type != "cpu":
        from mpbench.profile.device_profile import device_latency_text

        print(device_latency_text(args.model, args.agents, device, task=_task(args)), end="")
    return 0


def cmd_score(args: argparse.Namespace) -> int:
    from mpbench.predictions import score_predictions
    from mpbench.report.outputs import write_accuracy_tables

    out = _run_folder(args.out or DEFAULT_OUT)
    run = score_predictions(
        args.data,
        args.pred,
        split=args.split,
        map_spec=args.map,
        out=out,
        settings=_metric_settings(args),
        name=args.name,
        load_options=_load_options(args),
        task=_source_task(args),
    )
    print(write_accuracy_tables(run), end="")
    return 0


def cmd_predict(args: argparse.Namespace) -> int:
    from mpbench.predict_split import predict_split

    device = _device(args)
    result = predict_split(
        args.model,
        args.data,
        _check_out(args.out, folder=False),
        split=args.split,
        map_spec=args.map,
        checkpoint=args.checkpoint,
        task=_source_task(args),
        imports=args.imports,
        load_options=_load_options(args),
        device=device,
    )
    print(result.text(), end="")
    return 0


def cmd_list(args: argparse.Namespace) -> int:
    from mpbench.registry import import_models
    from mpbench.report.tables import models_table

    import_models(args.imports)
    print(models_table(args.pattern, args.family), end="")
    return 0


def cmd_table(args: argparse.Namespace) -> int:
    from mpbench.report.tables import render

    print(render(args.run, args.kind, args.format, args.reported), end="")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    from mpbench.train import TrainSettings, train
    from mpbench.train.memory import keep_freed_memory

    keep_freed_memory()

    given = {
        k: getattr(args, k)
        for k in ("epochs", "batch", "lr", "delta", "seed")
        if getattr(args, k) is not None
    }
    if args.patience is not None:
        given["patience"] = args.patience or None
    device = _device(args)
    settings = TrainSettings(
        **given,
        max_scenes=args.max_scenes,
        max_val_scenes=args.max_val_scenes,
        num_threads=args.threads,
        micro_batches=args.micro_batches,
        augment=not args.no_augment,
    )
    _held = _lock_checkpoint(_check_out(args.out, folder=False))  # until this returns
    info = train(
        args.model,
        data=args.data,
        map_spec=args.map,
        out=args.out,
        settings=settings,
        imports=args.imports,
        load_options=_load_options(args),
        task=_task(args),
        device=device,
        model_args=_model_args(args.model_arg),
        resume=args.resume,
    )
    if os.environ.get("RANK", "0") == "0":  # under torchrun, process 0 speaks
        val = info["val"]
        print(
            f"{info['out']}: task {info['task']['name']}, epoch {info['epoch']} of "
            f"{len(info['history'])}, val "
            f"{val['select']} {val['value']:.4f} ({info['seconds']:.1f} s)"
        )
        _record_regression(info, _load_options(args))
    return 0


def _lock_checkpoint(ckpt: Path):
    """A lock on checkpoint `ckpt` (`.CKPT.lock` beside it) for rank 0, which writes it, its
    sidecar and its resume state: two trainings of one CKPT would interleave them. None on
    the other torchrun ranks."""
    from mpbench.locks import hold

    if not _rank_zero():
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
    from mpbench.models import regression
    from mpbench.registry import create_model
    from mpbench.task import Task

    task = Task.from_json(info["task"])
    model = create_model(info["model"], task=task, checkpoint=Path(info["out"]))
    value = regression.measure(model, regression.regression_scenes(task, load_options))
    regression.record(Path(info["out"]), value)
    print(f"{info['out']}: regression set {value.metric}@{value.k} {value.value:.4f} m, recorded")


def cmd_goals(args: argparse.Namespace) -> int:
    from mpbench.goal_report import run_goals
    from mpbench.goals import GoalSettings

    given = {"n_goals": args.n_goals, "forgetting": args.forgetting, "accel_mps2": args.accel}
    try:
        settings = GoalSettings(**{k: v for k, v in given.items() if v is not None})
    except ValueError as e:
        raise MpbenchError(f"--n-goals / --forgetting / --accel: {e}") from None
    out = run_goals(args.source, args.map, args.split, args.png, settings, _load_options(args))
    print(out, end="")
    return 0
