"""`mpbench list`: the registered models, by pattern and family."""

from __future__ import annotations

from tests.cli.common import assert_one_line_error, run


def test_list(capsys):
    code, out, _ = run(capsys, "list")
    assert code == 0
    row = next(line for line in out.splitlines() if "constant_velocity" in line)
    assert "baseline" in row and "Traj." in row and "| no " in row
    code, out, _ = run(capsys, "list", "baselines.*", "--family", "baseline")
    assert code == 0 and "constant_velocity" in out
    code, _, err = run(capsys, "list", "nothing*")
    assert code == 2
    assert_one_line_error(err, "no registered model matches 'nothing*'")
    code, _, err = run(capsys, "list", "--family", "nope")
    assert code == 2
    assert_one_line_error(err, "--family 'nope'")
    code, out, _ = run(capsys, "list", "--family", "reference")
    assert code == 0 and "r18_k3_c1_r400" in out and "random weights" in out
