"""`mpbench run` checks each model's contract before any suite: a broken model is recorded
with the checklist's line and measured by no suite, the others run as before."""

from __future__ import annotations

import warnings

from mpbench.models.base import RandomWeightsWarning
from mpbench.profile.settings import CostSettings
from mpbench.run.suites import run_suites
from tests.check import models
from tests.profile.runtimes.tiny import TinyModel
from tests.registry_util import temp_model


def test_a_broken_model_fails_before_the_suites(tmp_path):
    broken = models.NoBatchAxis
    with (
        temp_model(broken.name, broken.create, modes=broken.modes),
        temp_model("tiny", TinyModel.create, modes=TinyModel.modes),
        warnings.catch_warnings(),
    ):
        warnings.simplefilter("ignore", RandomWeightsWarning)
        run = run_suites(
            [broken.name, "tiny"],
            ("accuracy", "complexity"),
            data="synthetic:scenes=20,seed=4",
            out=tmp_path,
            cost=CostSettings(agent_counts=(1,), quick=True),  # counted at 1 and 10 agents
            runtimes=("torch-eager",),  # no int8 runtime to export and score
        )
    assert [(e.model, e.kind) for e in run.errors] == [(broken.name, "check")]
    assert run.errors[0].message.startswith(
        "batch-first inputs: example_inputs(1): input 0 has shape (20, 1, 6), not a batch of one"
    )
    assert not [r for r in run.records if r.model == broken.name]
    assert {r.kind for r in run.records if r.model == "tiny"} >= {"accuracy", "complexity"}
