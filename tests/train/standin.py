"""The trainer's tests' stand-in model (`standin_train`: the paper's input layout, traj,
agent_mask, goal points, a few thousand weights), its registration for a test module, and a
short training of it on the synthetic source.

A test module uses them by importing the fixtures `registered` (autouse: the stand-in is in the
registry for that module only) and `cache_fixture` (`cache`: the module's scene cache)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from torch import nn

import mpbench.models.registry as registry
from mpbench.core.task import DEFAULT_TASK, Task
from mpbench.data.bulk import LoadOptions
from mpbench.models.base import Batch, TorchModel, as_tensors
from mpbench.models.features import CHANNELS, encode_tracks
from mpbench.models.goals import GoalSettings, goal_points_batch
from mpbench.models.registry import register_model
from mpbench.train import TrainSettings, train

DATA = "synthetic:scenes=80"  # 64 train, 8 val scenes


class _Net(nn.Module):
    def __init__(self, hidden: int, modes: int, t_obs: int, horizon: int):
        super().__init__()
        self.modes, self.horizon = modes, horizon
        self.enc = nn.Linear(t_obs * len(CHANNELS), hidden)
        self.goal = nn.Linear(2, hidden)
        self.head = nn.Linear(3 * hidden, modes * (2 * horizon + 1))

    def forward(self, traj, agent_mask, goals):
        h = torch.relu(self.enc(traj.flatten(2) * 0.1))  # (B, A, H)
        m = agent_mask.to(h.dtype)[..., None]
        ctx = (h * m).sum(1) / m.sum(1).clamp(min=1)
        g = torch.relu(self.goal(goals * 0.1)).mean(1)
        out = self.head(torch.cat([h[:, 0], ctx, g], -1))
        k, t = self.modes, self.horizon
        return 10 * out[:, : k * 2 * t].reshape(-1, k, t, 2), out[:, k * 2 * t :]


class StandIn(TorchModel):
    name = "standin_train"
    modes = 6

    def __init__(self, task: Task = DEFAULT_TASK, hidden: int = 16, seed: int = 0):
        super().__init__(task, hidden=hidden, seed=seed)

    def build(self) -> nn.Module:
        return _Net(self.config["hidden"], self.modes, self.task.t_obs, self.task.horizon)

    def encode(self, scenes, maps=None) -> Batch:
        tr = encode_tracks(scenes, self.task)
        goals = goal_points_batch(scenes, maps, GoalSettings().for_task(self.task))
        target = None if tr.target is None else torch.from_numpy(tr.target)
        return Batch(as_tensors(tr.traj, tr.agent_mask, goals), tr.origin, tr.heading, target,
                     tr.scene_ids)  # fmt: skip


class OtherStandIn(StandIn):
    name = "standin_other"


def standin_train(task: Task = DEFAULT_TASK, pretrained: bool = False, checkpoint=None, **kw):
    """A small stand-in for the trainer's tests."""
    return StandIn.create(task, checkpoint=checkpoint, pretrained=False, **kw)


@pytest.fixture(scope="module", autouse=True)
def registered():
    """`standin_train` in a copy of the registry, for this module's tests only."""
    registry._load()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(registry, "_MODELS", dict(registry._MODELS))
        register_model("standin_train", family="user", input_kind="Map* + Traj.", modes=6)(
            standin_train
        )
        yield


@pytest.fixture(scope="module", name="cache")
def cache_fixture(tmp_path_factory) -> Path:
    """The module's scene cache."""
    return tmp_path_factory.mktemp("cache")


def train_standin(out: Path, cache: Path, **kw):
    settings = TrainSettings(**{"epochs": 1, "batch": 16, **kw})
    return train("standin_train", DATA, "auto", out, settings,
                 load_options=LoadOptions(cache_dir=cache), progress=False)  # fmt: skip
