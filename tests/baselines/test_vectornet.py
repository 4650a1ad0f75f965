"""The VectorNet-style baseline's packed path (`VectorNetNet._packed_nodes`)."""

import contextlib

import pytest
import torch

from baselines.vectornet import LANE
from mpbench.core.task import parse_task
from mpbench.models.blocks import skipping_padding
from mpbench.models.registry import create_model


@pytest.mark.parametrize("task", ["av1", "av2"])
def test_training_on_real_vectors_only_gives_the_padded_path_values_and_gradients(task):
    """Map pieces shorter than V vectors (their tail padded): the paths that skip the padding
    (training, and eval within `skipping_padding`, as validation runs) give the padded eval
    path's trajectories, logits and parameter gradients."""
    torch.manual_seed(0)
    model = create_model("vectornet", task=parse_task(task), pretrained=False)
    poly = model.example_inputs(3, 6)[0]
    lanes = poly[0, :, :, LANE] > 0
    cut = lanes.any(-1).nonzero()[:, 0]
    for i, p in enumerate(cut.tolist()):  # lanes of 1, 4, 7, ... real vectors
        poly[0, p, 1 + 3 * i :] = 0.0
    vmask = poly[..., 4:8].any(-1)
    assert (vmask.sum(-1) < vmask.shape[-1]).sum() >= 5  # the padding is really there
    net = model.module
    results = []
    for mode in ("eval", "train", "eval-skipping"):
        net.train(mode == "train").zero_grad()
        with skipping_padding() if mode == "eval-skipping" else contextlib.nullcontext():
            traj, logits = net(poly, vmask, vmask.any(-1))
        (traj.square().sum() + logits.square().sum()).backward()
        grads = [p.grad.clone() for p in net.parameters()]
        results.append((traj.detach(), logits.detach(), grads))
    t0, l0, g0 = results[0]
    for t1, l1, g1 in results[1:]:
        torch.testing.assert_close(t1, t0, atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(l1, l0, atol=1e-5, rtol=1e-5)
        for a, b in zip(g1, g0, strict=True):  # float sums in another order: to the largest
            torch.testing.assert_close(a, b, atol=1e-4 * float(b.abs().max()), rtol=1e-3)


def test_the_eval_graph_compiles_without_a_graph_break():
    """`blocks.skips_padding` is a constant while dynamo traces (it used to read a ContextVar,
    which dynamo cannot trace: 6 graph breaks, 6 graphs), so torch-compile gets one graph."""
    model = create_model("vectornet")
    with torch.no_grad():
        explained = torch._dynamo.explain(model.module.eval())(*model.example_inputs(4))
    assert (explained.graph_count, explained.graph_break_count) == (1, 0)
