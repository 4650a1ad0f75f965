"""The one record every data source produces: a `Scene`, its agent-centric frame, and batches.

A Scene is one forecasting case: every agent's positions over the observed and future steps in the
city frame (float64 metres, full precision: Argoverse 1 coordinates reach ~4,800 m, where float32
rounds to ~0.5 mm), with a validity mask because real agents appear, vanish and have gaps.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import xxhash

#: Track categories, as Argoverse 2 numbers them; -1 where a source gives none (Argoverse 1).
TRACK_FRAGMENT, UNSCORED_TRACK, SCORED_TRACK, FOCAL_TRACK = 0, 1, 2, 3
NO_CATEGORY = -1

#: Observed displacement below which the focal agent counts as standing still (metres); its
#: heading is then taken over a longer window, or 0 if it never moved.
HEADING_MIN_DISPLACEMENT_M = 0.1


@dataclass(frozen=True)
class Timing:
    """How regular a scene's time steps are. Real Argoverse 1 data has gaps: report, never hide."""

    dt: float  #: nominal step, seconds
    max_gap: float  #: largest step between consecutive timestamps, seconds
    min_gap: float  #: smallest step, seconds
    span: float  #: last minus first timestamp, seconds

    #: A step further than this share of `dt` from `dt` makes the scene irregular.
    TOLERANCE = 0.5

    @property
    def irregular(self):
        """bool; elementwise for a Timing of arrays (`columns`)."""
        lo, hi = (1 - self.TOLERANCE) * self.dt, (1 + self.TOLERANCE) * self.dt
        return (self.max_gap > hi) | (self.min_gap < lo)

    @classmethod
    def columns(cls, timestamps: np.ndarray, offsets: np.ndarray, dt: np.ndarray) -> Timing:
        """`Timing.of` many scenes at once, as a Timing of (n,) arrays: scene i's timestamps are
        `timestamps[offsets[i]:offsets[i + 1]]` (sorted, seconds), its step `dt[i]` seconds."""
        offsets = np.asarray(offsets, np.int64)
        n = len(offsets) - 1
        lo, hi = offsets[:-1], offsets[1:]
        long = np.flatnonzero(hi - lo >= 2)
        max_gap, min_gap = np.array(dt, np.float64), np.array(dt, np.float64)
        span = np.zeros(n)
        if len(long):
            gaps = np.diff(timestamps)  # gap k: timestamps[k + 1] - timestamps[k]
            # Mask the gaps from one scene's last step to the next's first, then reduce each
            # scene over [its first gap, the next long scene's first gap).
            cut = hi[:-1] - 1
            cut = cut[(cut >= 0) & (cut < len(gaps))]
            up, down = gaps.copy(), gaps.copy()
            up[cut], down[cut] = -np.inf, np.inf
            max_gap[long] = np.maximum.reduceat(up, lo[long])
            min_gap[long] = np.minimum.reduceat(down, lo[long])
            span[long] = timestamps[hi[long] - 1] - timestamps[lo[long]]
        return cls(dt=np.array(dt, np.float64), max_gap=max_gap, min_gap=min_gap, span=span)

    @classmethod
    def of_many(cls, timestamps: np.ndarray, offsets: np.ndarray, dt: np.ndarray) -> list[Timing]:
        """`columns`, one Timing per scene."""
        c = cls.columns(timestamps, offsets, dt)
        return [
            cls(dt=d, max_gap=a, min_gap=b, span=sp)
            for d, a, b, sp in zip(
                c.dt.tolist(), c.max_gap.tolist(), c.min_gap.tolist(), c.span.tolist(), strict=True
            )
        ]

    def take(self, idx) -> Timing:
        """The scenes at `idx` of a Timing of arrays."""
        return Timing(self.dt[idx], self.max_gap[idx], self.min_gap[idx], self.span[idx])

    @classmethod
    def of(cls, timestamps: np.ndarray, dt: float) -> Timing:
        """Timing of sorted `timestamps` (T,) seconds with nominal step `dt` seconds."""
        if len(timestamps) < 2:
            return cls(dt=dt, max_gap=dt, min_gap=dt, span=0.0)
        gaps = timestamps[1:] - timestamps[:-1]
        return cls(
            dt=dt,
            max_gap=float(gaps.max()),
            min_gap=float(gaps.min()),
            span=float(timestamps[-1] - timestamps[0]),
        )


@dataclass(eq=False)
class Scene:
    """One forecasting case.

    Arrays (A agents, T = t_obs + t_fut steps):
      xy: (A, T, 2) float64, metres, city frame; NaN where not valid.
      valid: (A, T) bool, the agent was observed at that step.
      track_ids: (A,) str; object_types: (A,) str, as the source names them
        (Argoverse 1: AGENT / AV / OTHERS; Argoverse 2: vehicle, pedestrian, ...).
      categories: (A,) int8, Argoverse 2 track categories (FOCAL_TRACK, ...), NO_CATEGORY if none.
      timestamps: (T,) float64, seconds.
    """

    source: str  #: data source scheme: "av1", "av2", "synthetic"
    scene_id: str
    city: str
    xy: np.ndarray
    valid: np.ndarray
    t_obs: int  #: number of observed steps; the rest are the future (none in a test split)
    track_ids: np.ndarray
    object_types: np.ndarray
    categories: np.ndarray
    focal: int  #: index of the focal (scored) agent
    av: int  #: index of the recording vehicle, -1 if absent
    timestamps: np.ndarray
    dt: float  #: nominal step, seconds
    map_ref: str | None = None  #: map handle: a map file for Argoverse 2, None if not known

    @cached_property
    def timing(self) -> Timing:
        return Timing.of(self.timestamps, self.dt)

    @cached_property
    def digest(self) -> str:
        """The scene's content digest (`scene_digest`): what identifies it whatever its id or
        file (`mpbench.data.identity`); a store's scenes carry the one stored."""
        return scene_digest(self)

    @property
    def n_agents(self) -> int:
        return self.xy.shape[0]

    @property
    def t_fut(self) -> int:
        return self.xy.shape[1] - self.t_obs

    @property
    def has_future(self) -> bool:
        return self.t_fut > 0

    @property
    def xy_obs(self) -> np.ndarray:
        """(A, t_obs, 2) float64, metres, city frame."""
        return self.xy[:, : self.t_obs]

    @property
    def xy_fut(self) -> np.ndarray:
        """(A, t_fut, 2) float64, metres, city frame; t_fut = 0 in a test split."""
        return self.xy[:, self.t_obs :]

    @property
    def valid_obs(self) -> np.ndarray:
        return self.valid[:, : self.t_obs]

    @property
    def valid_fut(self) -> np.ndarray:
        return self.valid[:, self.t_obs :]

    def frame(self) -> AgentFrame:
        """The focal agent's frame at its last observed step."""
        return AgentFrame.of_track(self.xy_obs[self.focal], self.valid_obs[self.focal])

    def __repr__(self) -> str:
        return (
            f"Scene({self.source}:{self.scene_id}, {self.city}, agents={self.n_agents}, "
            f"steps={self.t_obs}+{self.t_fut}, dt={self.dt:g}s)"
        )


_SEP = b"\x00"


def scene_digest(scene: Scene) -> str:
    """The content digest of one scene (hex, XXH3-128; not for security): it hashes what a
    model sees and is scored on (positions where valid, validity, time stamps, categories,
    track ids, object types, focal agent, AV, city, observed steps), not the id, source, map
    reference or file, so one recording read from a folder, a link or an archive, or copied
    under another id, has one digest. Invalid positions count as zero, however parsed."""
    h = xxhash.xxh3_128()
    head = f"{scene.city};{scene.t_obs};{scene.focal};{scene.av};{scene.xy.shape}"
    h.update(head.encode())
    valid = np.ascontiguousarray(scene.valid, dtype=np.bool_)
    xy = np.where(valid[..., None], scene.xy, 0.0).astype("<f8", copy=False)
    h.update(valid.tobytes())
    h.update(np.ascontiguousarray(xy).tobytes())
    h.update(np.ascontiguousarray(scene.timestamps, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(scene.categories, dtype=np.int8).tobytes())
    for strings in (scene.track_ids, scene.object_types):
        h.update(_SEP.join(str(s).encode() for s in strings))
        h.update(_SEP)
    return h.hexdigest()


@dataclass(frozen=True)
class AgentFrame:
    """A rigid transform city -> agent frame: translate to `origin`, rotate `heading` to +x.

    origin: (2,) float64 metres, city frame; heading: radians, city frame.
    """

    origin: np.ndarray
    heading: float

    @classmethod
    def of_track(cls, xy: np.ndarray, valid: np.ndarray) -> AgentFrame:
        """Frame at the last valid point of one track, xy (T, 2) with valid (T,).

        The heading is that of the displacement from the latest earlier valid point at least
        HEADING_MIN_DISPLACEMENT_M away; 0 for an agent that never moved that far.
        """
        idx = np.flatnonzero(valid)
        if len(idx) == 0:
            raise ValueError("the track has no valid point to centre the frame on")
        origin = xy[idx[-1]].astype(np.float64)
        d = origin - xy[idx[:-1]]
        dist = np.hypot(d[:, 0], d[:, 1])
        far = np.flatnonzero(dist >= HEADING_MIN_DISPLACEMENT_M)
        heading = float(np.arctan2(d[far[-1], 1], d[far[-1], 0])) if len(far) else 0.0
        return cls(origin=origin, heading=heading)

    def _rotation(self) -> np.ndarray:
        c, s = np.cos(self.heading), np.sin(self.heading)
        return np.array([[c, -s], [s, c]])  # columns: the agent's x and y axes in the city frame

    def to_local(self, xy: np.ndarray) -> np.ndarray:
        """City-frame points (..., 2) -> agent frame (..., 2), float64."""
        return (np.asarray(xy, np.float64) - self.origin) @ self._rotation()

    def to_city(self, xy_local: np.ndarray) -> np.ndarray:
        """Agent-frame points (..., 2) -> city frame (..., 2), float64: the inverse of to_local."""
        return np.asarray(xy_local, np.float64) @ self._rotation().T + self.origin


@dataclass(frozen=True)
class SceneBatch:
    """Scenes of different agent counts padded to one array, in each focal agent's frame.

    xy: (B, A_max, T, 2) float32, metres, agent frame; 0 where not valid or padded.
    valid: (B, A_max, T) bool; agent_mask: (B, A_max) bool, False for padding.
    focal: (B,) int64, the focal agent's index in each scene.
    origin: (B, 2) float64 and heading: (B,) float64, each scene's AgentFrame.
    """

    xy: np.ndarray
    valid: np.ndarray
    agent_mask: np.ndarray
    focal: np.ndarray
    origin: np.ndarray
    heading: np.ndarray
    t_obs: int
    scene_ids: tuple[str, ...]

    @classmethod
    def of(cls, scenes: list[Scene]) -> SceneBatch:
        if not scenes:
            raise ValueError("cannot batch an empty list of scenes")
        steps = {(s.t_obs, s.xy.shape[1]) for s in scenes}
        if len(steps) > 1:
            raise ValueError(f"scenes differ in observed/total steps: {sorted(steps)}")
        t_obs, t = steps.pop()
        a_max = max(s.n_agents for s in scenes)
        b = len(scenes)
        xy = np.zeros((b, a_max, t, 2), np.float32)
        valid = np.zeros((b, a_max, t), bool)
        agent_mask = np.zeros((b, a_max), bool)
        frames = [s.frame() for s in scenes]
        for i, (s, f) in enumerate(zip(scenes, frames, strict=True)):
            a = s.n_agents
            xy[i, :a] = np.where(s.valid[..., None], f.to_local(s.xy), 0.0)
            valid[i, :a] = s.valid
            agent_mask[i, :a] = True
        return cls(
            xy=xy,
            valid=valid,
            agent_mask=agent_mask,
            focal=np.array([s.focal for s in scenes], np.int64),
            origin=np.stack([f.origin for f in frames]),
            heading=np.array([f.heading for f in frames]),
            t_obs=t_obs,
            scene_ids=tuple(s.scene_id for s in scenes),
        )

    def frame(self, i: int) -> AgentFrame:
        return AgentFrame(origin=self.origin[i], heading=float(self.heading[i]))
