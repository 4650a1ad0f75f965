"""What the model tests share: the registry's torch models, fresh instances for a task, scenes of
a task's length built in code, and scenes cut, padded or permuted."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from mpbench.core.scene import Scene
from mpbench.core.task import AV1, AV2, Task
from mpbench.models.base import RandomWeightsWarning, TorchModel
from mpbench.models.registry import cost_only, create_model, model_info
from tests.registry_util import create_for_test, shipped_models
from tests.scenes import make_scene

TASKS = (AV1, AV2)
#: Parametrise a test over both built-in tasks (its argument `task`).
EACH_TASK = pytest.mark.parametrize("task", TASKS, ids=[t.name for t in TASKS])


def _is_torch(name: str) -> bool:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RandomWeightsWarning)
        return isinstance(create_model(name), TorchModel)


TORCH = [n for n in shipped_models() if _is_torch(n)]
GOALS = [n for n in TORCH if model_info(n).input_kind == "Map* + Traj."]
#: The torch models with shipped weights (the reference architectures have none, by design).
SHIPPED = [n for n in TORCH if not cost_only(n)]


def fresh(name: str, task: Task = AV1, **kw) -> TorchModel:
    """Model `name` for `task` with its seeded random weights (and its TEST_OPTIONS)."""
    return create_for_test(name, short_rollout=False, task=task, pretrained=False, **kw)


def maps_for(name: str, maps):
    return maps if model_info(name).needs_map else None


def task_scene(
    task: Task,
    n_agents: int = 3,
    *,
    extra_obs: int = 0,
    extra_fut: int = 0,
    near: Scene | None = None,
    **kw,
) -> Scene:
    """`make_scene` with task.t_obs + extra_obs observed and task.horizon + extra_fut future
    steps; with `near` (a synthetic scene), on its map, around its focal agent's last position."""
    if near is not None:
        kw["origin"] = tuple(near.xy[near.focal, near.t_obs - 1])
    s = make_scene(n_agents, task.t_obs + extra_obs, task.horizon + extra_fut, **kw)
    if near is not None:
        s = dataclasses.replace(s, source=near.source, city=near.city, map_ref=near.map_ref)
    return s


def cut(scene: Scene, t_obs: int, horizon: int) -> Scene:
    """The same scene with only its last `t_obs` observed and first `horizon` future steps."""
    lo, hi = scene.t_obs - t_obs, scene.t_obs + horizon
    return dataclasses.replace(
        scene,
        xy=scene.xy[:, lo:hi],
        valid=scene.valid[:, lo:hi],
        t_obs=t_obs,
        timestamps=scene.timestamps[lo:hi],
    )


def front_padded(scene: Scene, steps: int) -> Scene:
    """The same scene with `steps` unobserved (NaN, invalid) steps before its first."""
    n = scene.n_agents
    before = scene.timestamps[0] - scene.dt * np.arange(steps, 0, -1)
    return dataclasses.replace(
        scene,
        xy=np.concatenate([np.full((n, steps, 2), np.nan), scene.xy], axis=1),
        valid=np.concatenate([np.zeros((n, steps), bool), scene.valid], axis=1),
        t_obs=scene.t_obs + steps,
        timestamps=np.concatenate([before, scene.timestamps]),
    )


def permuted(scene: Scene, perm: np.ndarray, scene_id: str | None = None) -> Scene:
    """The same scene with its agents in the order `perm`."""
    inv = np.argsort(perm)
    return dataclasses.replace(
        scene,
        scene_id=scene_id or scene.scene_id,
        xy=scene.xy[perm],
        valid=scene.valid[perm],
        track_ids=scene.track_ids[perm],
        object_types=scene.object_types[perm],
        categories=scene.categories[perm],
        focal=int(inv[scene.focal]),
        av=int(inv[scene.av]) if scene.av >= 0 else -1,
    )
