"""The argument parser of `mpbench`: options and help texts only; `mpbench.cli.commands`
does the work."""

from __future__ import annotations

import argparse
from pathlib import Path

from mpbench import __version__
from mpbench.cli.commands import (
    cmd_cache_list,
    cmd_cache_prune,
    cmd_data_export,
    cmd_data_info,
    cmd_goals,
    cmd_list,
    cmd_predict,
    cmd_profile,
    cmd_run,
    cmd_score,
    cmd_table,
    cmd_train,
)
from mpbench.predicting import BATCH
from mpbench.report.tables import TABLE_KINDS
from mpbench.suites import SUITES
from mpbench.train.settings import TrainSettings


def _add_import_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--import",
        dest="imports",
        action="append",
        default=[],
        metavar="MODULE",
        help="import a module that registers models; repeatable",
    )


def _add_device_option(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument(
        "--device",
        default="cpu",
        metavar="DEVICE",
        help=f"cpu (default), cuda or cuda:N: where {what} (never yet run on a GPU; CUDA where "
        "absent is an error)",
    )


def _add_task_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--task",
        metavar="TASK",
        help="av1 (2 s observed, 3 s predicted), av2 (5 s, 6 s) or obs=N,horizon=M in steps "
        "of 0.1 s (default: the source's own: av1: and synthetic -> av1, av2: -> av2)",
    )


def _add_load_options(p: argparse.ArgumentParser) -> None:
    _add_task_option(p)
    p.add_argument(
        "--split",
        default="all",
        help="train, val, test or all: the source's own split folders where it has them "
        "(train/ val/ test/ or test_obs/), else 80/10/10 by a hash of the scene id",
    )
    p.add_argument("--strict", action="store_true", help="stop at the first bad file")
    p.add_argument("--no-cache", action="store_true", help="parse again; neither read nor write")
    p.add_argument("--cache-dir", type=Path, help=_CACHE_DIR_HELP)
    p.add_argument(
        "--workers",
        type=int,
        help="processes that parse files (default: all cores) and, for run, that predict and "
        "score (default: 1, this process)",
    )


_CACHE_DIR_HELP = (
    "cache folder (default: $MPBENCH_CACHE_DIR, else $XDG_CACHE_HOME/mpbench, else "
    "~/.cache/mpbench)"
)


def _add_cache_parser(sub) -> None:
    cache = sub.add_parser(
        "cache", help="list or prune the stores of parsed scenes in the cache folder"
    ).add_subparsers(dest="cache_command", required=True, metavar="SUBCOMMAND")
    ls = cache.add_parser(
        "list",
        help="each store with its source, size, scenes, creation and last use",
        description="Lists the stores of parsed scenes (one per source and split loaded), most "
        "recently used first, with packs of the previous format and unfinished stores; nothing "
        "evicts them but `mpbench cache prune`.",
    )
    ls.add_argument("--cache-dir", type=Path, help=_CACHE_DIR_HELP)
    ls.set_defaults(func=cmd_cache_list)
    pr = cache.add_parser(
        "prune",
        help="remove stores unused for a while, or the least recently used beyond a size",
        description="Removes the stores not used for longer than --older-than, then the least "
        "recently used until the rest fit in --max-size; a store removed is parsed again when "
        "next loaded. Manifests and map caches are kept.",
    )
    pr.add_argument(
        "--older-than", metavar="D", help="a duration: 30d, 12h, 2w, 90m or a number of days"
    )
    pr.add_argument("--max-size", type=float, metavar="GB", help="keep at most this many GB")
    pr.add_argument("--dry-run", action="store_true", help="say what would go; remove nothing")
    pr.add_argument("--cache-dir", type=Path, help=_CACHE_DIR_HELP)
    pr.set_defaults(func=cmd_cache_prune)


_MAP_HELP = (
    "maps: auto (each scene's own map; default), none, osm:DIR, av1:DIR or av2:PATH, several "
    "joined by + (the first that covers a scene serves it)"
)


def _add_eval_options(p: argparse.ArgumentParser) -> None:
    """Options `run` and `score` share: maps, output, metric settings, loading."""
    p.add_argument("--map", default="auto", metavar="SPEC", help=_MAP_HELP)
    p.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="folder for run.json and its tables (default: runs/latest; runs/quick with "
        "--quick); models already recorded there are skipped",
    )
    p.add_argument(
        "--min-criterion",
        choices=("fde", "independent", "ade"),
        help="how the best of K=6 modes is chosen (default: the task's, fde): fde (official "
        "Argoverse 1 and 2: the mode of minimum FDE), independent (minADE and minFDE each "
        "minimised) or ade",
    )
    p.add_argument(
        "--miss-threshold",
        type=float,
        metavar="M",
        help="a miss is minFDE > M metres (default: the task's, 2.0 for Argoverse 1 and 2)",
    )
    _add_load_options(p)
    p.set_defaults(split="test")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mpbench",
        description="Accuracy and cost of vehicle motion predictors, measured side by side.",
    )
    parser.add_argument("--version", action="version", version=f"mpbench {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    data = sub.add_parser("data", help="inspect data sources").add_subparsers(
        dest="data_command", required=True, metavar="SUBCOMMAND"
    )
    info = data.add_parser(
        "info",
        help="scenes, cities, agents, steps, timing and rejected files of a source",
        description="SOURCE is av1:PATH (folder, CSV or .tar/.tar.gz/.tar.xz archive), "
        "av2:PATH (folder or scenario parquet), or synthetic[:agents=N,scenes=M,seed=S,world=W].",
    )
    info.add_argument("source", metavar="SOURCE")
    info.add_argument(
        "--map",
        metavar="SPEC",
        help="also report map coverage: auto (each scene's own map), none, osm:DIR, av1:DIR or "
        "av2:PATH, several joined by + (the first that covers a scene serves it)",
    )
    info.add_argument(
        "--against",
        metavar="SOURCE",
        help="print calibration statistics beside this source's (default for synthetic: the real "
        "Argoverse 1 sample in ../shared, if present)",
    )
    _add_load_options(info)
    info.set_defaults(func=cmd_data_info)

    export = data.add_parser(
        "export",
        help="write the synthetic world's scenes and map as Argoverse 1 or Argoverse 2 files",
        description="--format av1 (default): DIR/data/<scene_id>.csv (Argoverse 1 forecasting "
        "CSVs) and DIR/map_files/ (Argoverse 1 map files), scenes of 20 + 30 steps. --format "
        "av2: DIR/<split>/<id>/scenario_<id>.parquet and log_map_archive_<id>.json (Argoverse 2 "
        "motion forecasting: each scenario with the map around it), scenes of 50 + 60 steps, "
        "folders train, val and test for --split all; as in Argoverse 2, test scenarios hold "
        "their 50 observed steps only. --task defaults to the format's.",
    )
    export.add_argument("source", metavar="SOURCE", help="synthetic[:agents=N,scenes=M,seed=S]")
    export.add_argument("--out", type=Path, required=True, help="the folder to write into")
    export.add_argument(
        "--format",
        default="av1",
        metavar="FORMAT",
        help="av1 (Argoverse 1 CSVs and map files; default) or av2 (Argoverse 2 scenarios and "
        "map archives)",
    )
    _add_load_options(export)
    export.set_defaults(func=cmd_data_export)
    _add_cache_parser(sub)

    run = sub.add_parser(
        "run",
        help="the suites accuracy, complexity, latency and latency-data; write DIR/run.json, "
        "tables and plots",
        description="accuracy: fits the models that learn by fitting (the baselines) on the train "
        "split of SOURCE, or on --train (torch models use their checkpoints, whose epochs "
        "were selected on val) and scores them on --split (default test) at K=1 and K=6, "
        "on the task (--task; default the source's own). complexity: parameters and "
        "MACs/FLOPs of one scene of N agents from fvcore, torch's FlopCounterMode, thop "
        "and an analytic count, with coverage. latency: time per scene against N of each "
        "model's module on every runtime (--runtime; torch eager and compiled, ONNX "
        "Runtime fp32 and int8, torch int8) and of predict, with fits and the machine's "
        "compute floor; the int8 runtimes' predictions are scored as MODEL@RUNTIME "
        "accuracy rows. latency-data: predict and the module timed scene by scene over a "
        "seeded sample of the evaluated split, with percentiles over the scenes. Writes "
        "DIR/run.json after each model (a re-run into DIR skips what is there), then "
        "accuracy, breakdown, training, efficiency and latency tables (.md, .tex), latency.png, "
        "pareto.png, paper-check.md, latency_data.md / .png, map_size.md / .png, and prints "
        "the Markdown tables. Exit status 1 if a model failed (see run.json errors).",
    )
    which = run.add_mutually_exclusive_group(required=True)
    which.add_argument(
        "--all",
        action="store_true",
        help="every registered model but the reference architectures (family reference: "
        "random weights, for cost only; name them or use --family)",
    )
    which.add_argument(
        "--family",
        metavar="FAMILY",
        help="every model of one family: ours, baseline, user or reference",
    )
    which.add_argument(
        "--model",
        action="append",
        metavar="PATTERN",
        help="models by name or package.name, wildcards allowed ('baselines.*'); repeatable",
    )
    run.add_argument(
        "--data", default="synthetic", metavar="SOURCE", help="data source (default: synthetic)"
    )
    run.add_argument(
        "--train",
        metavar="SOURCE",
        help="fit the models that learn by fitting on this source instead (its train folder if "
        "it has official splits, else all of it); default: the train split of --data",
    )
    _add_import_option(run)
    run.add_argument(
        "--checkpoints",
        type=Path,
        metavar="DIR",
        help="a folder of MODEL.pt from `mpbench train`, used instead of the shipped weights",
    )
    run.add_argument(
        "--redo",
        action="append",
        default=[],
        metavar="PATTERN",
        help="measure these models again though DIR has them (new weights, a changed model): "
        "their records, with their MODEL@RUNTIME rows, are replaced; repeatable",
    )
    run.add_argument(
        "--batch",
        type=int,
        default=BATCH,
        metavar="N",
        help=f"scenes per predict call, the chunk a worker or rank scores (default {BATCH})",
    )
    run.add_argument(
        "--suite",
        nargs="+",
        choices=SUITES,
        default=list(SUITES),
        help="the suites to run (default: all of them)",
    )
    run.add_argument(
        "--quick",
        action="store_true",
        help="CI-sized timing repetitions (numbers for checking the pipeline, not for quoting)",
    )
    _add_device_option(
        run, "the latency suite times torch models (and ONNX Runtime, with its CUDA provider)"
    )
    run.add_argument(
        "--runtime",
        action="append",
        metavar="NAME",
        help="a runtime to time the models' modules on, and to score as MODEL@RUNTIME if not "
        "exact (repeatable; default: all of torch-eager, torch-compile, onnxruntime, "
        "onnxruntime-int8, torch-int8)",
    )
    _add_eval_options(run)
    run.set_defaults(func=cmd_run)

    prof = sub.add_parser(
        "profile",
        help="one model's MACs per module and per op at several agent counts, with coverage",
        description="The breakdown behind the complexity suite: MACs per module and per op for "
        "one scene of N agents, the totals of every counter (fvcore, FlopCounterMode, thop, "
        "analytic; corrected and raw) with the ops each had no rule for.",
    )
    prof.add_argument("model", metavar="MODEL", help="a registered torch model")
    prof.add_argument(
        "--agents", type=int, nargs="+", default=[1, 8, 32], metavar="N", help="default 1 8 32"
    )
    _add_task_option(prof)
    _add_import_option(prof)
    _add_device_option(prof, "the module is also timed per N (not on cpu: the suites time there)")
    prof.set_defaults(func=cmd_profile)

    score = sub.add_parser(
        "score",
        help="score a file of predictions made outside mpbench, as `run` scores a model",
        description="FILE is .npz (scene_id (S,) str, trajectories (S, K, H, 2), probabilities "
        "(S, K)), mpbench's .parquet (one row per scene and mode: scene_id, mode, probability, "
        "x_0..x_{H-1}, y_0..y_{H-1}) or av2-api's challenge .parquet (one row per scenario, "
        "track and mode: scenario_id, track_id (the focal track), probability (summing to 1 "
        "per scenario), predicted_trajectory_x and _y (lists of H)), city frame, metres, H the "
        "task's horizon (av1 30, av2 60 steps); it must cover every scene of the split. Scored "
        "by the task's leaderboard rules (av2: no p-metrics, probabilities as submitted).",
    )
    score.add_argument("--data", required=True, metavar="SOURCE", help="the scenes predicted")
    score.add_argument("--pred", type=Path, required=True, metavar="FILE", help="predictions")
    score.add_argument("--name", help="the model name to record (default: the file's stem)")
    _add_eval_options(score)
    score.set_defaults(func=cmd_score)

    pred = sub.add_parser(
        "predict",
        help="write a model's predictions for a split (no futures needed) as a submission file",
        description="Predicts every scene of --split (default test) that has the task's observed "
        "steps with its focal agent seen in them (as scoring selects), and writes the six most "
        "probable modes per scene, probabilities renormalised to sum to 1, city frame, in the "
        "format --out's suffix names: .parquet (av2 task: av2-api's challenge submission, the "
        "focal track of each scenario), .npz (any task: mpbench's, what `score` reads) or .h5 "
        "(av1 task: argoverse-api's generate_forecasting_h5 layout; needs h5py). A model that "
        "learns by fitting is fitted on the train split of SOURCE first. Excluded scenes are "
        "counted and named.",
    )
    pred.add_argument("model", metavar="MODEL", help="a registered model")
    pred.add_argument("--data", required=True, metavar="SOURCE", help="the scenes to predict")
    pred.add_argument("--out", type=Path, required=True, metavar="FILE", help="the file written")
    pred.add_argument("--map", default="auto", metavar="SPEC", help=_MAP_HELP)
    pred.add_argument(
        "--checkpoint", type=Path, metavar="CKPT", help="weights (`mpbench train`) to load"
    )
    _add_import_option(pred)
    _add_device_option(pred, "a torch model runs")
    _add_load_options(pred)
    pred.set_defaults(split="test", func=cmd_predict)

    lst = sub.add_parser("list", help="the registered models")
    lst.add_argument("pattern", nargs="?", default="*", metavar="PATTERN", help="wildcard")
    lst.add_argument("--family", help="ours, baseline, user or reference")
    _add_import_option(lst)
    lst.set_defaults(func=cmd_list)

    table = sub.add_parser("table", help="render a table from a run file's records")
    table.add_argument("run", type=Path, metavar="RUN.json", help="a run file, or its folder")
    table.add_argument(
        "--kind",
        default="accuracy",
        choices=TABLE_KINDS,
        help="accuracy (default), breakdown, efficiency, runtimes, latency, latency-terms, "
        "latency-data, map-size or training (how each learned checkpoint was trained)",
    )
    table.add_argument("--format", default="md", help="md, tex or csv")
    table.add_argument(
        "--reported",
        action="store_true",
        help="add the paper's published rows (Table 1 or 2), as a separate block marked reported",
    )
    table.set_defaults(func=cmd_table)
    tr = sub.add_parser(
        "train",
        help="train a torch model on the train split; keep the best epoch on val at CKPT",
        description="The paper's recipe: loss 0.75 NLL + ADE + 0.5 FDE, Adam, LR halved on "
        "plateaus, dropped points, quarter turns and 0.2 m noise. Validates on val each epoch "
        "and keeps the best at CKPT (with CKPT.json beside it). Under torchrun (gloo), "
        "`torchrun --nproc_per_node=W -m mpbench.train MODEL ...` trains data-parallel, the "
        "global batch split across the W processes.",
    )
    tr.add_argument("model", metavar="MODEL", help="a registered torch model")
    tr.add_argument("--data", default="synthetic", metavar="SOURCE", help="default: synthetic")
    tr.add_argument("--map", default="auto", metavar="SPEC", help=_MAP_HELP)
    tr.add_argument("--out", type=Path, required=True, metavar="CKPT", help="checkpoint file")
    d = TrainSettings()
    tr.add_argument("--epochs", type=int, help=f"at most this many (default {d.epochs})")
    tr.add_argument(
        "--patience",
        type=int,
        help=f"stop after N epochs without a better val metric (default {d.patience}; 0: never)",
    )
    tr.add_argument("--batch", type=int, help=f"global batch (default {d.batch})")
    tr.add_argument("--lr", type=float, help=f"Adam learning rate (default {d.lr:g})")
    tr.add_argument(
        "--delta",
        type=float,
        help=f"weight of the mode-ranking cross-entropy (default {d.delta:g}; 0: the paper's loss)",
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
    tr.add_argument("--max-scenes", type=int, metavar="N", help="only N train scenes")
    tr.add_argument("--max-val-scenes", type=int, metavar="N", help="only N val scenes")
    tr.add_argument("--threads", type=int, metavar="N", help="torch threads per process")
    tr.add_argument("--no-augment", action="store_true", help="no augmentations")
    tr.add_argument(
        "--resume",
        action="store_true",
        help="go on after the last finished epoch of a killed run of the same arguments "
        "(its state, CKPT's stem + .resume.pt, is written after every epoch); without a "
        "state, start afresh",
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
    _add_import_option(tr)
    _add_device_option(tr, "the model trains")
    _add_task_option(tr)
    tr.add_argument("--strict", action="store_true", help="stop at the first bad file")
    tr.add_argument("--no-cache", action="store_true", help="parse again; neither read nor write")
    tr.add_argument("--cache-dir", type=Path, help="cache folder (as for data info)")
    tr.add_argument("--workers", type=int, help="parser processes (default: all cores)")
    tr.set_defaults(func=cmd_train)
    goals = sub.add_parser(
        "goals",
        help="the map-based goal points: distance from the true end point to the nearest one",
        description="Goal points (paper, Map-based Features) for the focal agent of every scene "
        "of SOURCE: mean and median distance from its true position at 3 s to the nearest goal "
        "point, the share within 2 m, and the fallbacks used; --png draws a few scenes.",
    )
    goals.add_argument("source", metavar="SOURCE")
    goals.add_argument("--map", default="auto", metavar="SPEC", help=_MAP_HELP)
    goals.add_argument("--png", type=Path, metavar="FILE", help="draw a few scenes to FILE")
    goals.add_argument("--n-goals", type=int, metavar="N", help="goal points (default 32)")
    goals.add_argument("--forgetting", type=float, metavar="L", help="λ in (0, 1) (default 0.8)")
    goals.add_argument(
        "--accel",
        type=float,
        metavar="A",
        help="the circle's radius is H*v + A*H²/2 (m/s²; default 2; 0 is the paper's H*v)",
    )
    _add_load_options(goals)
    goals.set_defaults(split="val", func=cmd_goals)
    return parser
