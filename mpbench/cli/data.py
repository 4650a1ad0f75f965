"""`mpbench data info` (a source's scenes, cities, steps, timing and rejected files) and
`mpbench data export` (the synthetic world written as Argoverse 1 or 2 files)."""

from __future__ import annotations

import argparse
from pathlib import Path

from mpbench.cli.options import add_load_options, check_out, load_options_of

INFO_DESCRIPTION = (
    "SOURCE is av1:PATH (folder, CSV or .tar/.tar.gz/.tar.xz archive), "
    "av2:PATH (folder or scenario parquet), or synthetic[:agents=N,scenes=M,seed=S,world=W]."
)

EXPORT_DESCRIPTION = (
    "--format av1 (default): DIR/data/<scene_id>.csv (Argoverse 1 forecasting "
    "CSVs) and DIR/map_files/ (Argoverse 1 map files), scenes of 20 + 30 steps. --format "
    "av2: DIR/<split>/<id>/scenario_<id>.parquet and log_map_archive_<id>.json (Argoverse 2 "
    "motion forecasting: each scenario with the map around it), scenes of 50 + 60 steps, "
    "folders train, val and test for --split all; as in Argoverse 2, test scenarios hold "
    "their 50 observed steps only. --task defaults to the format's."
)


def add_arguments(sub) -> None:
    data = sub.add_parser("data", help="inspect data sources").add_subparsers(
        dest="data_command", required=True, metavar="SUBCOMMAND"
    )
    _add_info(data)
    _add_export(data)


def _add_info(data) -> None:
    info = data.add_parser(
        "info",
        help="scenes, cities, agents, steps, timing and rejected files of a source",
        description=INFO_DESCRIPTION,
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
    add_load_options(info)
    info.set_defaults(func=main_info)


def _add_export(data) -> None:
    export = data.add_parser(
        "export",
        help="write the synthetic world's scenes and map as Argoverse 1 or Argoverse 2 files",
        description=EXPORT_DESCRIPTION,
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
    add_load_options(export)
    export.set_defaults(func=main_export)


def main_info(args: argparse.Namespace) -> int:
    from mpbench.data.info import data_info

    print(data_info(args.source, args.split, load_options_of(args), args.map, args.against))
    return 0


def main_export(args: argparse.Namespace) -> int:
    from mpbench.data.synthetic.exports import export_scenes

    out = check_out(args.out, folder=True)
    print(export_scenes(args.source, args.split, load_options_of(args), out, args.format))
    return 0
