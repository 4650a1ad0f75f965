"""Helpers of the command-line tests: run `mpbench` in this process, check a one-line error."""

from __future__ import annotations

from pathlib import Path

from mpbench.cli import main

ROOT = Path(__file__).resolve().parents[2]
SYN = "synthetic:scenes=40,seed=2"


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(err: str, *names: str) -> None:
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("mpbench: error: "), err
    for name in names:
        assert name in lines[0], err
