"""The parser assembled from the command modules (`mpbench.cli.parser`): each module registers
its command, `--help` works for every command and subcommand, and none imports torch."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

from mpbench.cli import build_parser, main
from mpbench.cli.parser import COMMANDS
from tests.cli.common import ROOT


def test_help_exits_0(capsys):
    for argv in (["--help"], ["data", "info", "--help"]):
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 0
        assert "usage: mpbench" in capsys.readouterr().out


def _parsers(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    """(command path, parser) for the top level and every command and subcommand under it."""
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, child in action.choices.items():
                yield from _parsers(child, (*path, name))


#: The modules of mpbench/cli that are no command.
NOT_COMMANDS = {"__init__", "__main__", "options", "parser"}
PATHS = [path for path, _ in _parsers(build_parser())]


def test_every_command_module_registers_its_command_and_its_calls():
    top = dict(_parsers(build_parser()))
    commands = [path[0] for path in top if len(path) == 1]
    assert commands == [m.__name__.rsplit(".", 1)[1] for m in COMMANDS]
    modules = {p.stem for p in (ROOT / "mpbench" / "cli").glob("*.py")} - NOT_COMMANDS
    assert modules == set(commands)  # a command module in the folder is one the parser adds
    for path, parser in top.items():
        func = parser.get_default("func")
        if parser._subparsers is None:  # a command that runs: its own module's call
            assert func is not None and func.__module__ == f"mpbench.cli.{path[0]}", path
        else:
            assert func is None, path
    assert ("data", "info") in top and ("cache", "prune") in top


@pytest.mark.parametrize("path", PATHS, ids=lambda p: " ".join(p) or "mpbench")
def test_help_of_every_command_and_subcommand(capsys, path):
    with pytest.raises(SystemExit) as e:
        main([*path, "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(" ".join(("usage: mpbench", *path)) + " "), out


def test_no_help_imports_torch_onnxruntime_or_the_models():
    code = f"""
import sys
from mpbench.cli import main
for path in {PATHS!r}:
    try:
        main([*path, "--help"])
    except SystemExit:
        pass
print(sorted(m for m in ("torch", "onnxruntime", "baselines") if m in sys.modules))
"""
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines()[-1] == "[]", out.stdout
