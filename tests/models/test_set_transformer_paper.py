"""`set_transformer_paper`: the parameter count of the authors' class, counted from its layer
shapes here (not from the module), and what the model reads that `set_transformer` does not."""

from __future__ import annotations

import torch

from mpbench.core.task import AV1
from mpbench.models.registry import model_info
from mpbench.models.set_transformer_paper import last_positions
from tests.models.helpers import fresh

#: The authors' class `TrajectoryGenerator` (mapfe4mp `social_set_transformer_mm.py`) with its
#: defaults: token 20 x 2 displacements, width 64, 8 inducing points, 3 outputs, 30 x 2 values.
TOKEN, DIM, INDUCING, MODES, OUT = 40, 64, 8, 3, 60


def linear(n_in: int, n_out: int) -> int:
    return n_in * n_out + n_out


def mab(dim_q: int, dim_k: int) -> int:
    """fc_q (queries' width -> 64), fc_k and fc_v (keys' width -> 64), fc_o (64 -> 64)."""
    return linear(dim_q, DIM) + 2 * linear(dim_k, DIM) + linear(DIM, DIM)


def isab(dim_in: int) -> int:
    """Inducing points (1, 8, 64); mab0: inducing -> set, mab1: set -> inducing."""
    return INDUCING * DIM + mab(DIM, dim_in) + mab(dim_in, DIM)


AUTHORS_LAYERS = {
    "emb Linear(2, 64)": linear(2, DIM),  # declared, never called by the class's forward
    "ISAB(40, 64)": isab(TOKEN),
    "ISAB(64, 64)": isab(DIM),
    "PMA(64, 3 seeds)": MODES * DIM + mab(DIM, DIM),
    "SAB(64, 64)": mab(DIM, DIM),
    "regressor Linear(64, 60)": linear(DIM, OUT),
    "mode_confidences Linear(64, 1)": linear(DIM, 1),
}


def test_parameters_equal_the_authors_class_layer_for_layer():
    assert AUTHORS_LAYERS["ISAB(40, 64)"] == 29_184 and AUTHORS_LAYERS["ISAB(64, 64)"] == 33_792
    assert sum(AUTHORS_LAYERS.values()) == 100_605
    model = fresh("set_transformer_paper", AV1)
    net = model.module
    assert model.n_parameters() == 100_605
    ours = {
        "emb Linear(2, 64)": net.position,
        "ISAB(40, 64)": net.encoder[0],
        "ISAB(64, 64)": net.encoder[1],
        "PMA(64, 3 seeds)": net.pma,
        "SAB(64, 64)": net.sab,
        "regressor Linear(64, 60)": net.traj_head,
        "mode_confidences Linear(64, 1)": net.score_head,
    }
    for layer, module in ours.items():
        assert sum(p.numel() for p in module.parameters()) == AUTHORS_LAYERS[layer], layer
    assert model.modes == model_info("set_transformer_paper").modes == MODES
    assert model_info("set_transformer_paper").family == "ours"


def test_every_parameter_is_trained():
    """The class's unused `emb` is used here: every parameter gets a gradient."""
    model = fresh("set_transformer_paper", AV1)
    net = model.module.train()
    traj, logits = net(*model.example_inputs(5))
    (traj.sum() + logits.sum()).backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in net.parameters())


def test_last_positions_take_each_agents_last_valid_step():
    traj = torch.zeros(1, 3, 4, 6)
    traj[0, :, :, 0] = torch.arange(1.0, 5.0)  # x = 1, 2, 3, 4 at the four steps
    traj[0, 0, :, 4] = 1.0  # agent 0 observed throughout: x 4
    traj[0, 1, :2, 4] = 1.0  # agent 1 last seen at step 1: x 2
    traj[0, 1, 2:, 0] = 0.0  # (positions are 0 where not valid)
    # agent 2: never observed (padding): 0
    assert last_positions(traj)[0, :, 0].tolist() == [4.0, 2.0, 0.0]


def test_table2_and_the_paper_check_show_it_beside_the_six_mode_variant():
    from mpbench.report.paper_check import SAME_ARCHITECTURE
    from mpbench.report.table2 import SYSTEMS

    for ours in (SYSTEMS["Ours"], SAME_ARCHITECTURE["Ours"]):
        i = ours.index("set_transformer")
        assert ours[i + 1] == "set_transformer_paper"
