"""Each check of `mpbench check` fails, with one line naming the problem and what to change, on
a tiny model broken in that one way (`tests/check/models.py`), and passes on the unbroken one."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mpbench.check import Checklist, Subject, contract_checks
from mpbench.check.export import check_export, source_line
from mpbench.check.items import FAIL, PASS, SKIP
from mpbench.check.outputs import check_deterministic
from mpbench.check.settings import SETTINGS
from mpbench.check.subject import check_scenes
from mpbench.core.task import AV1
from mpbench.data.bulk import LoadOptions
from mpbench.maps.provider import open_maps
from tests.check import models
from tests.profile.runtimes.tiny import TinyModel


@pytest.fixture(scope="module")
def scenes():
    return check_scenes(AV1, load_options=LoadOptions(cache=False, progress=False))


def subject(cls, scenes, **settings) -> Subject:
    model = cls(task=AV1)
    return Subject(
        cls.name, model, AV1, cls.modes, open_maps("auto"), scenes, replace(SETTINGS, **settings)
    )


def only_failure(out: Checklist, name: str, *also: str) -> str:
    """The first failed item's line, which must be `name`'s and a single line (`also`: the
    items that fail after it for the same cause)."""
    assert [i.name for i in out.failures] == [name, *also], out.text()
    line = out.failures[0].text()
    assert "\n" not in line, line
    return line


def test_an_unbroken_model_passes_the_contract_checks(scenes):
    out = Checklist("tiny", "av1")
    preds = contract_checks(subject(TinyModel, scenes), out)
    assert [i.status for i in out.items] == [PASS] * 5, out.text()
    assert sorted(preds) == [1, 7, 64] and preds[64].trajectories.shape == (2, 2, 30, 2)
    assert out.exit_status() == 0 and "5 passed, 0 failed" in out.text()


def test_no_batch_axis_fails_naming_the_input(scenes):
    out = Checklist("no_batch_axis", "av1")
    contract_checks(subject(models.NoBatchAxis, scenes), out)
    line = only_failure(out, "batch-first inputs")
    assert "example_inputs(1): input 0 has shape (20, 1, 6), not a batch of one scene" in line
    assert "x[None]" in line and out.exit_status() == 1


def test_the_wrong_horizon_fails(scenes):
    out = Checklist("wrong_horizon", "av1")
    assert contract_checks(subject(models.WrongHorizon, scenes), out) is None
    line = only_failure(out, "predict", "module outputs")
    assert "20 steps predicted, the task's horizon is 30" in line
    assert "self.task.horizon steps (30 here)" in line
    module = out.failures[1].text()
    assert "returned trajectories (1, 2, 20, 2) and scores (1, 2), need (1, 2, 30, 2)" in module
    assert "self.task.horizon steps" in module


def test_probabilities_where_logits_are_declared_fail(scenes):
    out = Checklist("probabilities_as_logits", "av1")
    contract_checks(subject(models.ProbabilitiesAsLogits, scenes), out)
    line = only_failure(out, "logits or probabilities")
    assert "module_outputs is 'logits'" in line and "sum to 1: probabilities" in line
    assert "drop the softmax" in line and "module_outputs = PROBABILITIES" in line


def test_non_finite_outputs_fail_naming_the_agent_count(scenes):
    out = Checklist("nan_at_one_agent", "av1")
    assert contract_checks(subject(models.NanAtOneAgent, scenes), out) is None
    line = only_failure(out, "predict", "module outputs")
    assert line.startswith("✗ predict: at 1 agent: ") and "NaN or inf" in line
    assert "; to fix: find where it starts" in line
    assert "syn7-a1-train-000000" in line  # the scene at fault


def test_a_nondeterministic_predict_fails(scenes):
    class Noisy(TinyModel):
        name = "noisy"

        def predict(self, scenes, maps=None):
            pred = super().predict(scenes, maps)
            noise = np.random.default_rng().normal(0, 0.1, pred.trajectories.shape)
            return replace(pred, trajectories=pred.trajectories + noise)

    s, out = subject(Noisy, scenes), Checklist("noisy", "av1")
    check_deterministic(s, contract_checks(s, out), out)
    assert "two predict calls on the same scenes of 1 agent differ" in only_failure(
        out, "deterministic"
    )


def test_a_model_that_cannot_be_exported_fails_naming_the_loop(scenes):
    out = Checklist("per_scene_loop", "av1")
    check_export(subject(models.PerSceneLoop, scenes), out)
    line = only_failure(out, "ONNX export")
    assert "ONNX export (dynamic agent and batch axes) failed" in line
    assert "'traj'" in line and "batch axis" in line  # export_onnx's words (onnx.py)
    assert "a per-scene Python loop (for b in range(x.shape[0]))" in line
    assert "a static export works (--onnx-shapes static: one graph per agent count)" in line


def test_export_can_be_skipped(scenes):
    out = Checklist("per_scene_loop", "av1")
    check_export(subject(models.PerSceneLoop, scenes, export=False), out)
    assert [(i.status, i.line) for i in out.items] == [(SKIP, "--no-export")]


def test_the_line_torch_points_at_is_named():
    text = (
        "Could not guard on data-dependent expression Eq(u0, 1)\nThe following call raised "
        'this error:\n  File "/x/net.py", line 29, in forward\n    if x.abs().max() > 1e4:\n'
    )
    assert source_line(text) == "torch points at net.py:29 (if x.abs().max() > 1e4:)"
    assert source_line("no file named") == ""


def test_failure_items_are_one_line():
    out = Checklist("m", "av1")
    out.add("predict", FAIL, "first\nsecond")
    assert out.items[0].text() == "✗ predict: first second"
    assert out.first_failure() == "predict: first second"
    with pytest.raises(ValueError, match="check status"):
        out.add("x", "maybe", "")
