"""`mpbench list`: the registered models, by name pattern and family."""

from __future__ import annotations

import argparse

from mpbench.cli.options import add_import_option


def add_arguments(sub) -> None:
    lst = sub.add_parser("list", help="the registered models")
    lst.add_argument("pattern", nargs="?", default="*", metavar="PATTERN", help="wildcard")
    lst.add_argument("--family", help="ours, baseline, user or reference")
    add_import_option(lst)
    lst.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from mpbench.models.registry import import_models
    from mpbench.report.tables import models_table

    import_models(args.imports)
    print(models_table(args.pattern, args.family), end="")
    return 0
