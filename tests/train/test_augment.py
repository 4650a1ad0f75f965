"""`mpbench.train.augment`: quarter turns, dropped points and noise (the paper's), and the mirror
(p_mirror, ours): each exact, applied to inputs, goal points and target alike, a scene augmented
the same whichever batch it is in, and the mirror absent from the draws' stream when off (a
recipe without it draws what it drew before)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from mpbench.cli import main
from mpbench.core.errors import MpbenchError
from mpbench.core.task import AV1
from mpbench.models.features import track_channels
from mpbench.train import TrainSettings
from mpbench.train import augment as aug
from mpbench.train.data import collate
from mpbench.train.loss import loss
from tests.scenes import make_scene
from tests.train.standin import DATA, StandIn, registered  # noqa: F401 (fixture)

T = AV1.horizon


def _batch(n=3, agents=(4, 7, 2)):
    scenes = [make_scene(agents[i % len(agents)], seed=i, scene_id=f"s{i}") for i in range(n)]
    b = StandIn().encode(scenes)
    return scenes, b.inputs, b.target


def _layout(inputs):
    layout = aug.layout_of(StandIn(), inputs)
    assert layout == aug.Layout(
        (aug.Tracks(0, xy=(0,), vectors=(2,), flags=(4,), agent_mask=1, derived=True),),
        (aug.Points(2),),
    )
    return layout


def _apply(inputs, target, layout, k, mirror=None):
    """`aug.apply` with turns k and mirrors `mirror` ((B,) bool; None: the draws of a recipe
    without mirrors), nothing dropped, no noise."""
    traj = inputs[0]
    d = {
        "k": torch.as_tensor(k).expand(traj.shape[0]),
        "drop/0": torch.zeros(traj.shape[:3], dtype=torch.bool),
        "noise/0": torch.zeros((*traj.shape[:3], 2)),
    }
    if mirror is not None:
        d["mirror"] = torch.as_tensor(mirror)
    return aug.apply(inputs, target, layout, d)


def test_quarter_turns_rotate_inputs_and_target_together_exactly():
    _, inputs, target = _batch()
    layout = _layout(inputs)
    once, t1 = _apply(inputs, target, layout, 1)
    assert [x.shape for x in once] == [x.shape for x in inputs] and t1.shape == target.shape
    x, y = inputs[0][..., 0], inputs[0][..., 1]
    assert torch.equal(once[0][..., 0], -y) and torch.equal(once[0][..., 1], x)
    assert torch.equal(once[0][..., 2], -inputs[0][..., 3])  # velocity turns with positions
    assert torch.equal(once[0][..., 4:], inputs[0][..., 4:])  # valid and focal flags do not
    assert torch.equal(once[1], inputs[1])
    assert torch.equal(once[2][..., 0], -inputs[2][..., 1])  # goal points turn
    assert torch.equal(t1[..., 0], -target[..., 1]) and torch.equal(t1[..., 1], target[..., 0])
    twice, t2 = _apply(once, t1, layout, 1)
    half, th = _apply(inputs, target, layout, 2)
    assert all(torch.equal(a, b) for a, b in zip(twice, half, strict=True))
    assert torch.equal(t2, th)
    back, tb = _apply(*_apply(twice, t2, layout, 1), layout, 1)
    assert all(torch.equal(a, b) for a, b in zip(back, inputs, strict=True))
    assert torch.equal(tb, target)
    # the loss does not see a turn of the whole scene
    trajs = target[:, None] + torch.randn(target.shape[0], 6, T, 2)
    logits = torch.randn(target.shape[0], 6)
    turned = aug.rotate_pairs(trajs.flatten(1, 2), torch.ones(3, dtype=torch.long), (0,))
    a, b = loss(trajs, logits, target)[1], loss(turned.view_as(trajs), logits, t1)[1]
    assert a == pytest.approx(b, rel=1e-5)


def test_dropped_points_and_noise_keep_the_feature_rules():
    scenes, inputs, target = _batch()
    layout = _layout(inputs)
    s = TrainSettings(p_rotate=0.0, p_drop=1.0, drop_rate=0.5, p_noise=1.0)
    one = [tuple(x[i : i + 1] for x in inputs) for i in range(len(scenes))]
    draws = [aug.draw(x, layout, s, [0, 1, i]) for i, x in enumerate(one)]
    d = dict(zip(draws[0], collate([tuple(v.values()) for v in draws]), strict=True))
    out, t_out = aug.apply(inputs, target, layout, d)
    assert [x.shape for x in out] == [x.shape for x in inputs] and torch.equal(t_out, target)
    traj, new = inputs[0], out[0]
    valid, kept = traj[..., 4] > 0, new[..., 4] > 0
    assert (kept <= valid).all() and (kept < valid).any()  # some points dropped, none added
    assert torch.equal(kept[:, 0], valid[:, 0])  # never the focal agent's
    assert (new[:, 1:][~kept[:, 1:]] == 0).all()  # a dropped point is zero in every channel
    assert torch.equal(new[:, 0, -1, :2], torch.zeros(3, 2))  # the frame's origin stays put
    moved = (new[..., :2] - traj[..., :2])[kept]
    assert 0.1 < float(moved.std()) < 0.3  # N(0, 0.2 m)
    want = track_channels(new[..., :2].double().numpy(), kept.numpy())
    np.testing.assert_allclose(new[..., 2:4].numpy(), want[..., 2:4], atol=1e-5)
    # agents left without a point leave the agent mask
    assert torch.equal(out[1], inputs[1] & kept.any(-1))


def test_a_scene_is_augmented_alike_alone_or_in_any_batch():
    scenes, inputs, target = _batch(4, agents=(3, 9))
    layout = _layout(inputs)
    s = TrainSettings(p_rotate=1.0, p_drop=1.0, p_noise=1.0)
    one = [tuple(StandIn().encode([sc]).inputs) for sc in scenes]
    draws = [aug.draw(x, layout, s, [7, 2, i]) for i, x in enumerate(one)]

    def run(idx):
        d = [draws[i] for i in idx]
        d = dict(zip(d[0], collate([tuple(v.values()) for v in d]), strict=True))
        return aug.apply(collate([one[i] for i in idx]), target[idx], layout, d)

    both = run([0, 1, 2, 3])
    for i in range(4):
        alone = run([i])
        a = alone[0][0][0]
        assert torch.equal(both[0][0][i, : a.shape[0]], a)
        assert torch.equal(both[1][i], alone[1][0])


def test_a_mirror_negates_every_y_and_nothing_else_in_the_mirrored_scenes_only():
    _, inputs, target = _batch()
    layout = _layout(inputs)
    which = torch.tensor([True, False, True])
    out, t = _apply(inputs, target, layout, 0, which)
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
    twice, t2 = _apply(out, t, layout, 0, which)
    assert all(torch.equal(a, b) for a, b in zip(twice, inputs, strict=True))
    assert torch.equal(t2, target)


def test_a_mirror_comes_before_the_turn():
    _, inputs, target = _batch()
    layout = _layout(inputs)
    both, tb = _apply(inputs, target, layout, 1, torch.ones(3, dtype=bool))
    m, tm = _apply(inputs, target, layout, 0, torch.ones(3, dtype=bool))
    turned, tt = _apply(m, tm, layout, 1, torch.zeros(3, dtype=bool))
    assert all(torch.equal(a, b) for a, b in zip(both, turned, strict=True))
    assert torch.equal(tb, tt)


def test_without_p_mirror_the_draws_are_those_of_the_recipe_before_it():
    _, inputs, _ = _batch(1)
    layout = _layout(inputs)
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
