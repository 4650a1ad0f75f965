"""Constant velocity, as the Argoverse 1 baseline does it: the focal agent's mean velocity over
the observed steps, extrapolated over the horizon from its last observed position. K = 1."""

from __future__ import annotations

import numpy as np

from mpbench.contract import HORIZON, T_OBS, MapLookup, Prediction
from mpbench.registry import register_model
from mpbench.scene import Scene


class ConstantVelocity:
    modes = 1

    def __init__(self, t_obs: int = T_OBS, horizon: int = HORIZON):
        self.t_obs, self.horizon = t_obs, horizon

    def predict(self, scenes: list[Scene], maps: MapLookup | None = None) -> Prediction:
        """Mean velocity over the valid observed points of the last `t_obs` steps: the
        displacement from the first to the last, divided by the steps between them."""
        out = np.empty((len(scenes), 1, self.horizon, 2))
        steps = np.arange(1, self.horizon + 1)[:, None]
        for i, s in enumerate(scenes):
            lo = s.t_obs - self.t_obs
            xy = s.xy_obs[s.focal, lo:]
            idx = np.flatnonzero(s.valid_obs[s.focal, lo:])
            first, last = idx[0], idx[-1]
            v = (xy[last] - xy[first]) / max(last - first, 1)
            out[i, 0] = xy[last] + v * (steps + (self.t_obs - 1 - last))
        return Prediction(out, np.ones((len(scenes), 1)), tuple(s.scene_id for s in scenes))


@register_model(family="baseline", input_kind="Traj.", modes=1)
def constant_velocity(**kw) -> ConstantVelocity:
    """Constant velocity (Argoverse 1 baseline): mean observed velocity, extrapolated."""
    return ConstantVelocity(**kw)
