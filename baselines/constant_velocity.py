"""Constant velocity, as the Argoverse 1 baseline does it: the focal agent's mean velocity over
the task's observed steps, extrapolated over its horizon from the last observed position. K = 1.

A scene with fewer observed steps than the task's `t_obs` is read as if padded at the front with
unobserved steps (as the torch models read it): the mean is over the steps it has.
"""

from __future__ import annotations

import numpy as np

from mpbench.core.contract import MapLookup, Prediction, TaskSized
from mpbench.core.errors import MpbenchError
from mpbench.core.scene import Scene
from mpbench.core.task import DEFAULT_TASK, Task
from mpbench.models.registry import register_model


class ConstantVelocity(TaskSized):
    modes = 1

    def __init__(self, task: Task = DEFAULT_TASK):
        self.task = task

    def predict(self, scenes: list[Scene], maps: MapLookup | None = None) -> Prediction:
        """Mean velocity over the valid observed points of the last `t_obs` steps: the
        displacement from the first to the last, divided by the steps between them."""
        out = np.empty((len(scenes), 1, self.horizon, 2))
        steps = np.arange(1, self.horizon + 1)[:, None]
        for i, s in enumerate(scenes):
            lo = max(s.t_obs - self.t_obs, 0)
            xy = s.xy_obs[s.focal, lo:]
            idx = np.flatnonzero(s.valid_obs[s.focal, lo:])
            if not len(idx):
                raise MpbenchError(
                    f"scene {s.scene_id}: the focal agent has no valid point in the last "
                    f"{self.t_obs} observed steps"
                )
            first, last = idx[0], idx[-1]
            v = (xy[last] - xy[first]) / max(last - first, 1)
            out[i, 0] = xy[last] + v * (steps + (len(xy) - 1 - last))
        return Prediction(out, np.ones((len(scenes), 1)), tuple(s.scene_id for s in scenes))


@register_model(family="baseline", input_kind="Traj.", modes=1)
def constant_velocity(task: Task = DEFAULT_TASK) -> ConstantVelocity:
    """Constant velocity (Argoverse 1 baseline): mean observed velocity, extrapolated."""
    return ConstantVelocity(task)
