"""The reference architectures (family "reference"): what their docstrings claim of them, their
blocks, and that the accuracy suite and `run --all` leave them out."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mpbench.core.scene import AgentFrame
from mpbench.core.task import AV1, AV2
from mpbench.maps.raster import DrivableMap
from mpbench.models.reference.heatmap import MISS_RADIUS_M, greedy_endpoints
from mpbench.models.reference.raster import AgentRaster, map_raster, pixel_centres
from mpbench.models.reference.resnet import ResNet18, imagenet_resnet18
from mpbench.models.registry import cost_only, create_model, list_models, model_info
from mpbench.profile.counting import count_macs
from mpbench.run.context import resolve_models

REFERENCE = ("ctsconv", "gohome", "home", "r18_k3_c1_r100", "r18_k3_c1_r400")


def n_params(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def test_the_five_are_registered_as_reference_with_random_weights():
    assert tuple(list_models(family="reference")) == REFERENCE
    for name in REFERENCE:
        info = model_info(name)
        assert cost_only(name) and "random weights" in info.summary
        assert create_model(name, raster_px=64) if name.startswith("r18") else True
    assert create_model("home").weights["source"] == "random"


def test_resnet18_is_the_published_imagenet_model():
    assert n_params(imagenet_resnet18()) == 11_689_512
    features = ResNet18(3, 3)(torch.zeros(1, 3, 100, 100))
    assert features.shape == (1, 512, 4, 4)


@pytest.mark.parametrize("task", [AV1, AV2], ids=["av1", "av2"])
def test_the_raster_baselines_are_resnet18_on_3_channels_per_step(task):
    a, b = create_model("r18_k3_c1_r100", task=task), create_model("r18_k3_c1_r400", task=task)
    assert a.n_parameters() == b.n_parameters()
    stem = a.module.trunk.stem[0]
    assert stem.in_channels == 3 * task.t_obs and stem.kernel_size == (7, 7)
    trunk = n_params(a.module.trunk) - n_params(stem)
    assert trunk == 11_689_512 - 3 * 64 * 49 - (512 * 1000 + 1000)  # the ImageNet trunk's rest
    assert a.example_inputs(3)[2].shape[-2:] == (100, 100)
    assert b.example_inputs(3)[2].shape[-2:] == (400, 400)


def test_home_reads_45_channels_at_argoverse_1():
    m = create_model("home")
    assert m.module.encoder[0][0].in_channels == 45
    assert m.example_inputs(2)[2].shape == (1, 5, 224, 224)


@pytest.mark.parametrize("name", REFERENCE)
def test_counters_agree_at_full_size(name):
    """fvcore, FlopCounterMode and the closed form within 1 % (r400 at its 400 pixels)."""
    m = create_model(name)
    fv, th, an = (count_macs(m, 33, c) for c in ("fvcore", "torch", "analytic"))
    assert fv.macs == th.macs and fv.coverage == th.coverage == 1.0
    assert fv.macs == pytest.approx(an.macs, rel=0.01), (fv.by_op, an.by_op)


def test_the_r400_raster_costs_16_times_the_r100_one_in_its_stem():
    a = count_macs(create_model("r18_k3_c1_r100"), 1, "analytic").by_op
    b = count_macs(create_model("r18_k3_c1_r400"), 1, "analytic").by_op
    assert b["stem"] == 16 * a["stem"]


def test_agents_are_drawn_where_they_are():
    px, extent = 20, 40.0  # 2 m pixels
    traj = torch.zeros(1, 2, 3, 6)
    traj[..., 4] = 1.0
    traj[0, 0, :, 5] = 1.0  # the focal agent, at the origin
    traj[0, 1, :, 0], traj[0, 1, :, 1] = 9.0, -5.0  # another, 9 m ahead and 5 m to the right
    traj[0, 1, 0, 4] = 0.0  # not seen at the first step
    image = AgentRaster(px, extent)(traj, torch.ones(1, 2, dtype=torch.bool))
    assert image.shape == (1, 2, 3, px, px)
    centres = torch.tensor(pixel_centres(px, extent), dtype=torch.float32)
    focal = centres[image[0, 0, 0] > 0].mean(dim=0)
    other = centres[image[0, 1, 1] > 0].mean(dim=0)
    assert torch.allclose(focal, torch.zeros(2), atol=1.0)
    assert torch.allclose(other, torch.tensor([9.0, -5.0]), atol=1.0)
    assert image[0, 1, 0].sum() == 0  # invalid steps are not drawn
    masked = AgentRaster(px, extent)(traj, torch.tensor([[True, False]]))
    assert masked[0, 1].sum() == 0


def test_the_map_raster_is_in_the_focal_frame():
    m = DrivableMap.empty("X", (-50.0, -50.0, 50.0, 50.0), 0.5)
    m.raster[:, : m.raster.shape[1] // 2] = True  # drivable where city x < 0
    facing_west = AgentFrame(origin=np.zeros(2), heading=np.pi)
    layers = map_raster(m, facing_west, 16, 32.0, 2)
    assert layers.shape == (2, 16, 16)
    assert layers[0, :, 10:].all() and not layers[0, :, :6].any()  # ahead is drivable
    assert layers[1].any() and not (layers[1] > layers[0]).any()  # the edge lies on it
    assert not map_raster(None, facing_west, 16, 32.0, 5).any()


def test_greedy_endpoints_keep_apart_and_take_the_best_first():
    rng = np.random.default_rng(0)
    positions = torch.tensor(rng.uniform(-10, 10, (1, 400, 2)), dtype=torch.float32)
    scores = torch.tensor(rng.normal(size=(1, 400)), dtype=torch.float32)
    ends, picked = greedy_endpoints(scores, positions, 6)
    assert picked[0, 0] == scores.max()
    gaps = torch.cdist(ends[0], ends[0]) + torch.eye(6) * 1e3
    assert gaps.min() >= MISS_RADIUS_M


def test_cost_only_models_are_left_out_of_all_and_of_accuracy(tmp_path):
    every = resolve_models(None)
    assert not set(every) & set(REFERENCE) and "vectornet" in every
    assert resolve_models(["home"]) == ["home"]
    from mpbench.run.suites import run_suites

    run = run_suites(["home"], ("accuracy",), data="synthetic:scenes=20,seed=1", out=tmp_path)
    assert not [r for r in run.records if r.model == "home"]
