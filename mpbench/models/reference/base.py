"""`ReferenceModel`: what the five reference architectures (family "reference") share.

They are the comparison systems of the paper's Table 2, built from their papers to measure what
they cost, never trained here: every instance has random (seeded) weights and says so
(`weights = {"source": "random"}`; the factories never look for shipped checkpoints), so their
predictions are well-formed but meaningless, and the accuracy suite does not score them.

Inputs, as `encode` gives them and `example_inputs(n_agents, ...)` makes them (B = 1 there):
`traj` (B, A, t_obs, 6) float32 and `agent_mask` (B, A) bool, exactly the paper's models'
(`mpbench.models.features`: focal agent first, focal frame, metres), then the scene context of
each architecture (`context` / `example_context`): a map raster or map lanes. Whatever the
module renders from the agents (the raster models draw them into their image) it renders itself,
so that the agent count is an axis of every input the profilers see.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from torch import Tensor

from mpbench.core.contract import MapLookup
from mpbench.core.scene import AgentFrame, Scene
from mpbench.core.task import Task
from mpbench.models.base import Batch, TorchModel, as_tensors
from mpbench.models.features import Tracks, encode_tracks, example_tracks, track_channels

#: What the summaries and records say of the weights.
RANDOM_WEIGHTS = "random (untrained) weights: for cost only"


class ReferenceModel(TorchModel):
    """A reference architecture: `context` adds its scene inputs after (traj, agent_mask)."""

    #: the published figures' source, for docstrings and tables
    paper: ClassVar[str] = ""

    @classmethod
    def build_random(cls, task: Task, **overrides: Any) -> ReferenceModel:
        """A model with seeded random weights (there are no trained ones; a `checkpoint=`
        still loads one)."""
        overrides.setdefault("pretrained", False)
        return cls.create(task, **overrides)

    def context(self, scenes: list[Scene], maps: MapLookup | None, tracks: Tracks) -> list:
        """The scene inputs after (traj, agent_mask): numpy arrays, batched over `scenes`."""
        raise NotImplementedError

    def example_context(self, **sizes: Any) -> list:
        """The scene inputs of the made-up example scene (B = 1)."""
        raise NotImplementedError

    def encode(self, scenes: list[Scene], maps: MapLookup | None = None) -> Batch:
        tr = encode_tracks(scenes, self.task)
        inputs = as_tensors(tr.traj, tr.agent_mask, *self.context(scenes, maps, tr))
        target = valid = None
        if tr.target is not None:
            target, valid = as_tensors(tr.target, tr.target_valid)
        return Batch(inputs, tr.origin, tr.heading, target, tr.scene_ids, valid)

    def example_inputs(self, n_agents: int, **sizes: Any) -> tuple[Tensor, ...]:
        xy, valid = example_tracks(n_agents, self.task)
        arrays = [track_channels(xy, valid), valid.any(axis=-1), *self.example_context(**sizes)]
        return as_tensors(*arrays)


def scene_maps(scenes: list[Scene], maps: MapLookup | None) -> list:
    """Each scene's DrivableMap, or None (no lookup, or no map for that scene)."""
    return [None if maps is None else maps.lookup(s).map for s in scenes]


def frames(tracks: Tracks) -> list[AgentFrame]:
    """The focal frame of each scene of a batch."""
    return [
        AgentFrame(origin=tracks.origin[i], heading=float(tracks.heading[i]))
        for i in range(len(tracks.scene_ids))
    ]


def stack(arrays: list[np.ndarray]) -> np.ndarray:
    """Same-shaped per-scene arrays -> one batch array."""
    return np.stack(arrays).astype(np.float32)


class RasterReferenceModel(ReferenceModel):
    """A reference that reads a map raster: context (map_raster (B, map_layers, px, px)), the
    first `map_layers` of `raster.MAP_LAYERS`, at the config's `raster_px` and `extent_m`."""

    map_layers: ClassVar[int] = 1

    def context(self, scenes: list[Scene], maps: MapLookup | None, tracks: Tracks) -> list:
        from mpbench.models.reference.raster import map_raster

        c = self.config
        pairs = zip(scene_maps(scenes, maps), frames(tracks), strict=True)
        return [
            stack(
                [map_raster(m, f, c["raster_px"], c["extent_m"], self.map_layers) for m, f in pairs]
            )
        ]

    def example_context(self) -> list:
        from mpbench.models.reference.raster import example_map_raster

        c = self.config
        return [example_map_raster(c["raster_px"], c["extent_m"], self.map_layers)]


class LaneReferenceModel(ReferenceModel):
    """A reference that reads map lanes (`lanes`): context (lanes (B, L, P, 4), lane_mask
    (B, L, P)); `example_inputs(n_agents, n_polylines)` takes the lanelet count, so the map-size
    sweep (`mpbench.run.cost.map_sweep`) applies. Sets `lane_settings` from its config."""

    loose_keys = ("seed", "example_lanes")

    def __init__(self, task: Task, example_lanes: int, seed: int, lanes: dict, **config: Any):
        from dataclasses import asdict

        from mpbench.models.reference.lanes import LaneSettings

        cfg = LaneSettings(**lanes)
        super().__init__(task, example_lanes=example_lanes, seed=seed, **asdict(cfg), **config)
        self.lane_settings = cfg

    def context(self, scenes: list[Scene], maps: MapLookup | None, tracks: Tracks) -> list:
        from mpbench.models.reference.lanes import batch_lanes, lanelets

        cfg = self.lane_settings
        pairs = zip(scene_maps(scenes, maps), frames(tracks), strict=True)
        return list(batch_lanes([lanelets(m, f, cfg) for m, f in pairs], cfg.points))

    def example_context(self, n_polylines: int | None = None) -> list:
        from mpbench.models.reference.lanes import example_lanes

        n = self.config["example_lanes"] if n_polylines is None else n_polylines
        return list(example_lanes(n, self.lane_settings))

    def example_inputs(self, n_agents: int, n_polylines: int | None = None) -> tuple[Tensor, ...]:
        """One made-up scene of `n_agents` agents and `n_polylines` lanelets (default: the
        config's `example_lanes`), straight lanes side by side (`lanes.example_lanes`)."""
        return super().example_inputs(n_agents, n_polylines=n_polylines)

    def map_polylines_in(self, inputs: tuple[Tensor, ...]) -> int:
        """Lanelets in encoded inputs, summed over the batch."""
        return int(inputs[3].any(dim=-1).sum())
