"""`mpbench.train.augment`'s mirror (p_mirror): exact, applied to inputs, goal points and target
alike, and absent from the draws' stream when off (a recipe without it draws what it drew
before). The paper's augmentations are tested in tests/train/test_train.py."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from mpbench.cli import main
from mpbench.core.errors import MpbenchError
from mpbench.train import TrainSettings
from mpbench.train import augment as aug
from tests.scenes import make_scene
from tests.train.standin import DATA, StandIn, registered  # noqa: F401 (fixture)


def _batch(n=3):
    scenes = [make_scene((4, 7, 2)[i % 3], seed=i, scene_id=f"s{i}") for i in range(n)]
    b = StandIn().encode(scenes)
    return b.inputs, b.target, aug.layout_of(StandIn(), b.inputs)


def _draws(traj, k, mirror):
    return {
        "k": torch.as_tensor(k).expand(traj.shape[0]),
        "drop/0": torch.zeros(traj.shape[:3], dtype=torch.bool),
        "noise/0": torch.zeros((*traj.shape[:3], 2)),
        "mirror": torch.as_tensor(mirror),
    }


def test_a_mirror_negates_every_y_and_nothing_else_in_the_mirrored_scenes_only():
    inputs, target, layout = _batch()
    which = torch.tensor([True, False, True])
    out, t = aug.apply(inputs, target, layout, _draws(inputs[0], 0, which))
    x = inputs[0]
    assert torch.equal(out[0][which][..., 1], -x[which][..., 1])  # y
    assert torch.equal(out[0][which][..., 3], -x[which][..., 3])  # dy
    for c in (0, 2, 4, 5):  # x, dx, valid, focal
        assert torch.equal(out[0][..., c], x[..., c])
    assert torch.equal(out[0][~which], x[~which])
    assert torch.equal(out[1], inputs[1])  # the agent mask
    assert torch.equal(out[2][which][..., 1], -inputs[2][which][..., 1])  # goal points
    assert torch.equal(t[which][..., 1], -target[which][..., 1])
    assert torch.equal(t[~which], target[~which])
    twice, t2 = aug.apply(out, t, layout, _draws(inputs[0], 0, which))
    assert all(torch.equal(a, b) for a, b in zip(twice, inputs, strict=True))
    assert torch.equal(t2, target)


def test_a_mirror_comes_before_the_turn():
    inputs, target, layout = _batch()
    both, tb = aug.apply(inputs, target, layout, _draws(inputs[0], 1, torch.ones(3, dtype=bool)))
    m, tm = aug.apply(inputs, target, layout, _draws(inputs[0], 0, torch.ones(3, dtype=bool)))
    turned, tt = aug.apply(m, tm, layout, _draws(inputs[0], 1, torch.zeros(3, dtype=bool)))
    assert all(torch.equal(a, b) for a, b in zip(both, turned, strict=True))
    assert torch.equal(tb, tt)


def test_without_p_mirror_the_draws_are_those_of_the_recipe_before_it():
    inputs, _, layout = _batch(1)
    off = TrainSettings(p_rotate=1.0, p_drop=1.0, p_noise=1.0)
    on = TrainSettings(p_rotate=1.0, p_drop=1.0, p_noise=1.0, p_mirror=1.0)
    a, b = aug.draw(inputs, layout, off, [3, 1, 0]), aug.draw(inputs, layout, on, [3, 1, 0])
    assert not bool(a["mirror"]) and bool(b["mirror"])
    assert all(torch.equal(a[k], b[k]) for k in a if k != "mirror")
    share = np.mean(
        [
            bool(aug.draw(inputs, layout, TrainSettings(p_mirror=0.5), [0, 0, i])["mirror"])
            for i in range(400)
        ]
    )
    assert 0.4 < share < 0.6


@pytest.mark.parametrize("bad", [-0.1, 1.5])
def test_p_mirror_outside_0_1_is_refused(bad):
    with pytest.raises(MpbenchError, match="p_mirror"):
        TrainSettings(p_mirror=bad)


def test_the_cli_trains_with_p_mirror_and_records_it(tmp_path):
    out = tmp_path / "m.pt"
    argv = ["train", "standin_train", "--data", DATA, "--out", str(out), "--epochs", "1",
            "--batch", "32", "--max-scenes", "32", "--p-mirror", "0.5",
            "--cache-dir", str(tmp_path / "cache")]  # fmt: skip
    assert main(argv) == 0
    info = json.loads(out.with_suffix(".json").read_text())
    assert info["settings"]["p_mirror"] == 0.5
