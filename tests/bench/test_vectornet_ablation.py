"""The VectorNet ablation's rows (the benchmark itself trains, by hand): each variant builds a
model and names real training settings, so that no row fails an hour into a run."""

from __future__ import annotations

import dataclasses

import pytest

from mpbench.bench.vectornet_ablation import BASE, VARIANTS
from mpbench.models.registry import create_model
from mpbench.train import TrainSettings


@pytest.mark.parametrize("variant", VARIANTS, ids=lambda v: v.name)
def test_each_variant_builds_its_model_and_settings(variant):
    model = create_model("vectornet", pretrained=False, **variant.model_args)
    assert all(model.config[k] == v for k, v in variant.model_args.items())
    fields = {f.name for f in dataclasses.fields(TrainSettings)}
    assert set(BASE) | set(variant.settings) <= fields


def test_variant_names_are_unique():
    names = [v.name for v in VARIANTS]
    assert len(names) == len(set(names))
