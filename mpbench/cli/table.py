"""`mpbench table`: one table rendered from a run file's records (no model, no torch)."""

from __future__ import annotations

import argparse
from pathlib import Path

from mpbench.report.tables import TABLE_KINDS


def add_arguments(sub) -> None:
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
    table.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from mpbench.report.tables import render

    print(render(args.run, args.kind, args.format, args.reported), end="")
    return 0
