"""The argument parser of `mpbench`, assembled from the command modules: each module of
`COMMANDS` adds its own subcommand (`add_arguments`) and does its work (`main`)."""

from __future__ import annotations

import argparse

from mpbench import __version__
from mpbench.cli import cache, check, data, goals, predict, profile, run, score, table, train
from mpbench.cli import list as list_command

#: The command modules, in the order `mpbench --help` lists them.
COMMANDS = (data, cache, check, run, profile, score, predict, list_command, table, train, goals)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mpbench",
        description="Accuracy and cost of vehicle motion predictors, measured side by side.",
    )
    parser.add_argument("--version", action="version", version=f"mpbench {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.add_arguments(sub)
    return parser
