"""`mpbench check MODEL` from the command line: the checklist on stdout, exit 0 with no failure,
1 with one (its line naming the problem), 2 for a model that is not registered."""

from __future__ import annotations

import pytest

from tests.check import models
from tests.cli.common import assert_one_line_error, run
from tests.profile.runtimes.tiny import TinyModel
from tests.registry_util import temp_model

CHEAP = ("--no-compile", "--no-export")


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """One cache folder for the module: the check's scenes are generated once."""
    return str(tmp_path_factory.mktemp("cache"))


def test_a_model_keeping_the_contract_exits_0(capsys, cache):
    with temp_model("tiny", TinyModel.create, modes=TinyModel.modes):
        code, out, _ = run(capsys, "check", "tiny", *CHEAP, "--cache-dir", cache)
    lines = out.splitlines()
    assert code == 0, out
    assert lines[0] == "mpbench check tiny (task av1)"
    assert lines[1].startswith("! weights: tiny: no trained weights for task av1")
    assert "✓ predict matches module: " in out and "- torch.compile: --no-compile" in out
    assert lines[-1] == "8 passed, 0 failed, 1 warning, 2 skipped"


def test_a_broken_model_exits_1_with_one_line_naming_the_problem(capsys, cache):
    cls = models.WrongHorizon
    with temp_model(cls.name, cls.create, modes=cls.modes):
        code, out, _ = run(capsys, "check", cls.name, *CHEAP, "--task", "av2", "--cache-dir", cache)
    assert code == 1
    failed = [line for line in out.splitlines() if line.startswith("✗ ")]
    assert failed[0].startswith("✗ predict: at 1 agent: 50 steps predicted, the task's horizon")
    assert "to fix: predict self.task.horizon steps (60 here)" in failed[0]


def test_an_unknown_model_is_a_one_line_error(capsys):
    code, _, err = run(capsys, "check", "no_such_model")
    assert code == 2
    assert_one_line_error(err, "unknown model 'no_such_model'")
