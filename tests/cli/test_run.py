"""`mpbench run`: records and tables written, resumed and redone; its errors."""

from __future__ import annotations

import pytest

from mpbench.cli import main
from tests.cli.common import SYN, assert_one_line_error, run


def test_run_writes_records_and_tables(capsys, tmp_path):
    argv = ["run", "--model", "constant_velocity", "--data", SYN, "--out", str(tmp_path / "r")]
    argv += ["--cache-dir", str(tmp_path / "c"), "--suite", "accuracy"]
    code, out, err = run(capsys, *argv)
    assert code == 0, err
    assert "| constant_velocity | Traj." in out
    assert f"Scored on {SYN}, the synthetic world's generated test split" in out
    for name in ("run.json", "accuracy.md", "accuracy.tex"):
        assert (tmp_path / "r" / name).is_file()
    md = (tmp_path / "r" / "accuracy.md").read_text()
    assert md.startswith(out.rstrip()) and "Command: `" in md and "Environment: git" in md
    code, out2, err = run(capsys, *argv)  # resumed: nothing left to do
    assert code == 0 and out2 == out and "constant_velocity: already in" in err
    code, _, err = run(capsys, *argv, "--redo", "constant_velocity")
    assert code == 0 and "already in" not in err
    code, _, err = run(capsys, *argv, "--redo", "nearest_neighbour")
    assert code == 2
    assert_one_line_error(err, "--redo 'nearest_neighbour' matches none of the models run")


def test_run_errors(capsys, tmp_path):
    code, out, err = run(capsys, "run", "--model", "constant_velocty", "--out", str(tmp_path))
    assert code == 2 and out == ""
    assert_one_line_error(err, "'constant_velocty'", "did you mean constant_velocity")
    code, _, err = run(
        capsys,
        "run",
        "--all",
        "--data",
        "synthetic:scenes=1",
        "--out",
        str(tmp_path),
        "--cache-dir",
        str(tmp_path / "c"),
    )
    assert code == 2
    assert_one_line_error(err, "split test of synthetic:scenes=1 has no scenes")
    code, _, err = run(capsys, "run", "--all", "--miss-threshold", "-1", "--out", str(tmp_path))
    assert code == 2
    assert_one_line_error(err, "--miss-threshold")
    for argv in (
        ["run"],
        ["run", "--all", "--model", "x"],
        ["run", "--all", "--min-criterion", "x"],
    ):
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2


def test_run_family(capsys, tmp_path):
    code, _, err = run(capsys, "run", "--family", "nope", "--out", str(tmp_path))
    assert code == 2
    assert_one_line_error(err, "--family 'nope'", "reference")
    with pytest.raises(SystemExit) as e:
        main(["run", "--all", "--family", "reference"])
    assert e.value.code == 2


@pytest.mark.parametrize(
    ("given", "suites"),
    [
        ([], ("accuracy", "complexity", "latency", "latency-data")),
        (["--suite", "latency", "accuracy"], ("accuracy", "latency")),
        (["--suite", "complexity", "--suite", "accuracy", "--suite", "complexity"],
         ("accuracy", "complexity")),
    ],
)  # fmt: skip
def test_suite_is_repeatable(given, suites):
    """`--suite a --suite b` runs both (argparse's last-wins kept only b), each once, in order."""
    from mpbench.cli.parser import build_parser
    from mpbench.cli.run import suites_of

    args = build_parser().parse_args(["run", "--all", *given])
    assert suites_of(args) == suites
