"""`TorchModel.module_outputs`: a module's scores are logits (softmax, the default) or
probabilities (as they are), checked either way: non-finite scores, negative probabilities, ones
above 1 or not summing to 1 are a one-line MpbenchError naming the model and the scene, never
scored quietly; `mpbench run` records it as the model's error at that scene."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import pytest
import torch
from torch import nn

from mpbench.core.contract import LOGITS, PROBABILITIES, module_outputs_of
from mpbench.core.errors import MpbenchError
from mpbench.core.task import AV1
from mpbench.models.base import Batch, TorchModel
from mpbench.run.chunks import predict_chunk
from mpbench.run.records import RunError
from tests.scenes import make_scene


class _Echo(nn.Module):
    """forward(scores (B, K)) -> (zeros (B, K, H, 2), the scores): what `encode` put in."""

    def __init__(self, horizon: int):
        super().__init__()
        self.horizon = horizon

    def forward(self, scores):
        return scores.new_zeros(*scores.shape, self.horizon, 2), scores


class Scripted(TorchModel):
    """Two modes whose module returns SCORES[scene_id] (else DEFAULT) as its scores."""

    name = "test_scripted"
    modes = 2
    SCORES: ClassVar[dict[str, list[float]]] = {}
    DEFAULT: ClassVar[list[float]] = [0.0, float(np.log(3.0))]  #: softmax [1/4, 3/4]

    def build(self) -> nn.Module:
        return _Echo(self.task.horizon)

    def encode(self, scenes, maps=None) -> Batch:
        rows = [self.SCORES.get(s.scene_id, self.DEFAULT) for s in scenes]
        ids = tuple(s.scene_id for s in scenes)
        n = len(scenes)
        return Batch(
            (torch.tensor(rows, dtype=torch.float32),), np.zeros((n, 2)), np.zeros(n), None, ids
        )


class ScriptedProbabilities(Scripted):
    name = "test_scripted_p"
    module_outputs = PROBABILITIES
    DEFAULT: ClassVar[list[float]] = [0.25, 0.75]


SCENES = [make_scene(scene_id=f"scene-{i}", seed=i) for i in range(3)]


@pytest.fixture(autouse=True)
def _no_scores():
    yield
    Scripted.SCORES = {}


def test_logits_are_the_default_and_softmaxed():
    """By hand: logits [0, ln 3] -> softmax [1/4, 3/4]; the contract's default is LOGITS."""
    model = Scripted(AV1)
    assert model.module_outputs == LOGITS and module_outputs_of(object()) == LOGITS
    np.testing.assert_allclose(model.predict(SCENES).probabilities, [[0.25, 0.75]] * 3, 1e-6)


def test_probabilities_are_taken_as_they_are():
    """By hand: declared probabilities [0.2, 0.8] stay [0.2, 0.8] (softmax would give 0.35)."""
    Scripted.SCORES = {s.scene_id: [0.2, 0.8] for s in SCENES}
    model = ScriptedProbabilities(AV1)
    assert module_outputs_of(model) == PROBABILITIES
    np.testing.assert_allclose(model.predict(SCENES).probabilities, [[0.2, 0.8]] * 3, 1e-6)


@pytest.mark.parametrize(
    ("cls", "scores", "message"),
    [
        (ScriptedProbabilities, [-0.2, 1.2], "negative probabilities"),
        (ScriptedProbabilities, [1.5, 0.0], "probabilities above 1"),
        (ScriptedProbabilities, [0.5, 0.4], "probabilities not summing to 1"),
        (ScriptedProbabilities, [float("nan"), 1.0], "NaN or inf probabilities"),
        (Scripted, [float("inf"), 0.0], "NaN or inf logits"),
        (Scripted, [float("nan"), 0.0], "NaN or inf logits"),
    ],
    ids=["negative", "above_one", "sum", "nan_p", "inf_logit", "nan_logit"],
)
def test_bad_scores_are_refused(cls, scores, message):
    """The module's scores of scene-1 alone are bad: one line naming the model, the fault, the
    scene and the declared kind."""
    Scripted.SCORES = {"scene-1": scores}
    with pytest.raises(MpbenchError, match=message) as err:
        cls(AV1).predict(SCENES)
    text = str(err.value)
    assert text.startswith(f"{cls.name}: its module returned ") and "\n" not in text
    assert "for scene scene-1 " in text and "1 scene(s) of the batch: scene-1" in text
    assert f"declared module_outputs = '{cls.module_outputs}'" in text


def test_within_the_tolerance_is_accepted():
    """Probabilities summing to 1 + 5e-4 (within PROBABILITY_SUM_TOL) are taken as they are."""
    Scripted.SCORES = {"scene-1": [0.3, 0.7005]}
    p = ScriptedProbabilities(AV1).predict(SCENES).probabilities
    np.testing.assert_allclose(p[1], [0.3, 0.7005], 1e-6)


def test_run_records_the_scene():
    """In a run (`predict_chunk`), the refusal is the model's RunError at that scene."""
    Scripted.SCORES = {"scene-2": [-0.5, 1.5]}
    err, _ = predict_chunk(ScriptedProbabilities(AV1), "p", SCENES, None, 2, AV1.horizon)
    assert isinstance(err, RunError) and err.scene_id == "scene-2"
    assert "negative probabilities for scene scene-2" in err.message


def test_unknown_declaration_is_refused():
    class Odd(Scripted):
        module_outputs = "scores"

    with pytest.raises(MpbenchError, match="module_outputs must be 'logits' or 'probabilities'"):
        Odd(AV1)
