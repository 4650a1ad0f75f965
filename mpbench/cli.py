"""The `mpbench` command line: argument parsing only; each command calls one function.

Commands that need no model (`--help`, `data info`) must not import torch: imports of heavy
modules live inside the command functions.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mpbench import __version__
from mpbench.errors import MpbenchError


def _add_load_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--split", default="all", help="train, val, test (80/10/10 by id hash) or all")
    p.add_argument("--strict", action="store_true", help="stop at the first bad file")
    p.add_argument("--no-cache", action="store_true", help="parse again; neither read nor write")
    p.add_argument(
        "--cache-dir",
        type=Path,
        help="cache folder (default: $MPBENCH_CACHE_DIR, "
        "else $XDG_CACHE_HOME/mpbench, else ~/.cache/mpbench)",
    )
    p.add_argument("--workers", type=int, help="parser processes (default: all cores)")


def _load_options(args: argparse.Namespace):
    from mpbench.data.bulk import LoadOptions

    if args.workers is not None and args.workers < 1:
        raise MpbenchError(f"--workers {args.workers}: must be at least 1")
    return LoadOptions(
        strict=args.strict,
        cache=not args.no_cache,
        cache_dir=args.cache_dir,
        workers=args.workers,
    )


def cmd_data_info(args: argparse.Namespace) -> int:
    from mpbench.data.info import data_info

    print(data_info(args.source, args.split, _load_options(args), args.map, args.against))
    return 0


def cmd_data_export(args: argparse.Namespace) -> int:
    from mpbench.data.synthetic.export import export_av1

    print(export_av1(args.source, args.split, _load_options(args), args.out))
    return 0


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
        help="write the synthetic world's scenes as Argoverse 1 CSVs and its map as Argoverse 1 "
        "map files",
    )
    export.add_argument("source", metavar="SOURCE", help="synthetic[:agents=N,scenes=M,seed=S]")
    export.add_argument("--out", type=Path, required=True, help="folder for data/ and map_files/")
    _add_load_options(export)
    export.set_defaults(func=cmd_data_export)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except MpbenchError as e:
        print(f"mpbench: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mpbench: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
