"""The synthetic world's road network: lanes as centre-line polylines with a lane graph.

A jittered grid of intersections joined by roads (some bowed into curves): arterials with two or
three lanes in each direction and faster speed limits, local streets with one or two (right-hand
traffic), some with parking strips at the kerb. At every intersection, connector lanes (cubic
curves) join each incoming lane to the outgoing lanes it may take, tagged left / straight /
right. Intersections of three or more roads have traffic signals or, on their minor axis, stop
signs. Every lane is resampled at ~1 m, and all lanes are concatenated into flat arrays so that
the traffic simulation can look positions up for thousands of agents at once.

The drivable raster burns every lane centre line with half a lane width (and the parking strips)
at 1 m per pixel, its pixels centred on integer city coordinates as Argoverse 1 rasters are.
A world is built once per seed and memoised in-process (`build_world`, `world_map`).

`build_world` runs the steps in order: the grid and its roads, their lanes, parking strips and
pedestrian paths (`roads`), the connectors and traffic controls at intersections (`junctions`),
then here the flat lane arrays, the successor table, the vehicle slots and the drivable raster.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, fields

import numpy as np

from mpbench.data.synthetic import libm
from mpbench.data.synthetic.junctions import (
    LEFT,
    RIGHT,
    STRAIGHT,
    TURN_NAMES,
    connect,
    place_controls,
)
from mpbench.data.synthetic.roads import (
    CONNECTOR,
    ROAD,
    centre_lines,
    draw_network,
    headings,
    lay_roads,
    left_normals,
    resample,
)
from mpbench.data.synthetic.settings import DEFAULT_WORLD, WorldSettings
from mpbench.maps.cities import SYNTHETIC
from mpbench.maps.raster import DrivableMap
from mpbench.maps.rasterize import burn_segments, polyline_segments

__all__ = [
    "CONNECTOR",
    "DEFAULT_WORLD",
    "LANE_MARGIN_M",
    "LEFT",
    "RIGHT",
    "ROAD",
    "STRAIGHT",
    "STRIP_MARGIN_M",
    "TURN_NAMES",
    "World",
    "WorldSettings",
    "build_world",
    "left_normals",
    "resample",
    "world_map",
]

SEED_ROOT = 0x5EED  #: a world's generator is seeded with (SEED_ROOT, seed)
#: How far the drivable area reaches beyond half a lane and half a parking strip, metres.
LANE_MARGIN_M, STRIP_MARGIN_M = 0.25, 0.3
CURVE_WINDOW = 4  #: points (~4 m) over which a lane's curvature is taken for its speed limit
TINY = 1e-6  #: floor of the curvature and of its segment length, against division by zero


@dataclass(frozen=True, eq=False)
class _LaneArrays:
    """The lanes' points and per-lane spans, as `World` holds them (its docstring says what)."""

    pts: np.ndarray
    heading: np.ndarray
    vlim: np.ndarray
    off: np.ndarray
    n: np.ndarray
    length: np.ndarray
    ds: np.ndarray


@dataclass(frozen=True, eq=False)
class World(_LaneArrays):
    """The lanes of one world as flat arrays (L lanes, M points in all).

    pts: (M, 2) float64 m, city frame; heading: (M,) rad; vlim: (M,) m/s, curve speed limit.
    off, n: (L,) int64, each lane's first point and point count; length, ds: (L,) m, its length
    and point spacing. kind: (L,) ROAD / CONNECTOR; turn: (L,) connector tag (-1 on roads);
    limit: (L,) m/s, the road's speed limit (a connector's: that of the road it leads to).
    succ: (L, S) int64 successor lanes, -1 padded; succ_p: (L, S) cumulative choice weights.
    end_node: (L,) the intersection a road lane ends at (-1 for connectors); group: (L,) its
    signal phase group (0 or 1; -1 where unsignalised); stop_sign: (L,) bool, the lane ends at a
    stop sign. road: (L,) the road a road lane runs along (-1 for connectors); rank: (L,) its
    place among the lanes of its direction, 0 the leftmost (beside the road's centre line), -1
    for connectors. node_xy: (J, 2); signal: (J,) bool; cycle_s: (J,) signal cycle, seconds;
    junction_m: (J,) radius of the drivable disc at each intersection. slot_lane, slot_s,
    slot_xy: where moving vehicles may be placed. park_xy, park_heading: parking spots; strips:
    the parking strips' centre lines, (N_i, 2) each; walk_xy, walk_heading: pedestrian paths.
    """

    seed: int
    settings: WorldSettings
    kind: np.ndarray
    turn: np.ndarray
    limit: np.ndarray
    succ: np.ndarray
    succ_p: np.ndarray
    end_node: np.ndarray
    group: np.ndarray
    stop_sign: np.ndarray
    road: np.ndarray
    rank: np.ndarray
    node_xy: np.ndarray
    signal: np.ndarray
    cycle_s: np.ndarray
    junction_m: np.ndarray
    slot_lane: np.ndarray
    slot_s: np.ndarray
    slot_xy: np.ndarray
    park_xy: np.ndarray
    park_heading: np.ndarray
    strips: tuple[np.ndarray, ...]
    walk_xy: np.ndarray
    walk_heading: np.ndarray
    map: DrivableMap

    @property
    def n_lanes(self) -> int:
        return len(self.off)

    def lane(self, i: int) -> np.ndarray:
        """Centre line of lane i, (n_i, 2) metres."""
        return self.pts[self.off[i] : self.off[i] + self.n[i]]

    def approach_lanes(self) -> np.ndarray:
        """Road lanes that end at an intersection of three or more roads, (K,) lane ids."""
        return np.flatnonzero((self.kind == ROAD) & ((self.group >= 0) | self.stop_sign))


def _speed_limit(line: np.ndarray, a_lat: float, v_max: float) -> np.ndarray:
    """(N,) m/s: sqrt(a_lat / curvature), the curvature taken over ~4 m of a polyline (N, 2)."""
    if len(line) < 3:
        return np.full(len(line), v_max)
    h = np.unwrap(libm.arctan2(*np.diff(line, axis=0).T[::-1]))
    seg = np.hypot(*np.diff(line, axis=0).T)
    w = min(CURVE_WINDOW, len(h) - 1)
    dh = np.abs(h[w:] - h[:-w]) / np.maximum(seg[w:] * w, TINY)
    kappa = np.concatenate([np.full(w // 2 + 1, dh[0]), dh, np.full(w - w // 2, dh[-1])])
    return np.minimum(np.sqrt(a_lat / np.maximum(kappa[: len(line)], TINY)), v_max)


def _flatten(lines: list[np.ndarray], s: WorldSettings) -> _LaneArrays:
    """All lanes' points concatenated, with each lane's offset, point count and length, and
    each point's heading and curve speed limit."""
    n = np.array([len(ln) for ln in lines])
    length = np.array([np.hypot(*np.diff(ln, axis=0).T).sum() for ln in lines])
    return _LaneArrays(
        pts=np.concatenate(lines),
        heading=np.concatenate([headings(ln) for ln in lines]),
        vlim=np.concatenate([_speed_limit(ln, s.a_lat_ms2, s.v_max_ms) for ln in lines]),
        off=np.concatenate([[0], np.cumsum(n)[:-1]]),
        n=n,
        length=length,
        ds=length / (n - 1),
    )


def _slots(
    flat: _LaneArrays, n_road_lanes: int, s: WorldSettings
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where moving vehicles may be placed: every `slot_m` along each road lane, half a slot
    clear of its ends. (lane (K,), distance along it (K,) m, position (K, 2) m)."""
    lane, along = [], []
    for i in range(n_road_lanes):
        ss = np.arange(s.slot_m / 2, flat.length[i] - s.slot_m / 2, s.slot_m)
        lane.append(np.full(len(ss), i))
        along.append(ss)
    lane_a, along_a = np.concatenate(lane), np.concatenate(along)
    xy = flat.pts[flat.off[lane_a] + np.rint(along_a / flat.ds[lane_a]).astype(int)]
    return lane_a, along_a, xy


def _concat(parts: list[np.ndarray], empty_shape: tuple[int, ...]) -> np.ndarray:
    return np.concatenate(parts) if parts else np.zeros(empty_shape)


@functools.lru_cache(maxsize=8)
def build_world(seed: int = 0, settings: WorldSettings = DEFAULT_WORLD) -> World:
    """The world of `seed`: the same lanes, graph and raster on every call and machine.

    Its steps draw from one generator in a fixed order (the grid and each road's draws, the
    roads' bows, then the traffic controls), which a seed's world depends on."""
    s = settings
    rng = np.random.default_rng([SEED_ROOT, seed])
    net = draw_network(rng, s)
    laid = lay_roads(net, centre_lines(rng, net, s), s)
    lanes, side = laid.lanes, laid.kerbside
    n_road_lanes = len(lanes)
    succ = connect(lanes, laid.arriving, laid.leaving, net.degree, s)
    flat = _flatten(lanes.lines, s)
    turn = np.array(lanes.turn, np.int8)
    succ_a, succ_p = _successor_table(succ, turn, s.turn_weights)
    controls = place_controls(rng, net, lanes, n_road_lanes, s)
    slot_lane, slot_s, slot_xy = _slots(flat, n_road_lanes, s)
    junction_m = net.trim_m - s.trim_extra_m
    return World(
        seed=seed,
        settings=s,
        **{f.name: getattr(flat, f.name) for f in fields(_LaneArrays)},
        kind=np.array(lanes.kind, np.int8),
        turn=turn,
        limit=np.array(lanes.limit),
        succ=succ_a,
        succ_p=succ_p,
        end_node=np.array(lanes.end_node),
        group=controls.group,
        stop_sign=controls.stop_sign,
        road=np.array(lanes.road, np.int64),
        rank=np.array(lanes.rank, np.int64),
        node_xy=net.node_xy,
        signal=controls.signal,
        cycle_s=controls.cycle_s,
        junction_m=junction_m,
        slot_lane=slot_lane,
        slot_s=slot_s,
        slot_xy=slot_xy,
        park_xy=_concat(side.park_xy, (0, 2)),
        park_heading=_concat(side.park_heading, (0,)),
        strips=tuple(side.strips),
        walk_xy=np.concatenate(side.walk_xy),
        walk_heading=np.concatenate(side.walk_heading),
        map=_raster(lanes.lines, side.strips, net.node_xy, junction_m, s, seed),
    )


def _successor_table(
    succ: list[list[int]], turn: np.ndarray, weights: tuple[float, float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """(L, S) successors padded with -1 and (L, S) cumulative choice probabilities (1 padded),
    the turns weighted by `weights` (straight, left, right) over those a lane offers."""
    width = max(len(x) for x in succ)
    table = np.full((len(succ), width), -1, np.int64)
    cum = np.ones((len(succ), width))
    for i, nxt in enumerate(succ):
        if not nxt:
            raise AssertionError(f"lane {i} has no successor")
        w = np.array([weights[turn[j]] if turn[j] >= 0 else 1.0 for j in nxt])
        table[i, : len(nxt)] = nxt
        cum[i, : len(nxt)] = np.cumsum(w) / w.sum()
    return table, cum


def _raster(lanes, strips, node_xy, junction_m, s: WorldSettings, seed: int) -> DrivableMap:
    """Lane centre lines burnt with half a lane width; parking strips and the middle of each
    junction (a disc of radius `junction_m` (J,) m about `node_xy` (J, 2)) too. Pixel centres
    lie on integer city coordinates, so the Argoverse 1 raster export needs no resampling."""
    allpts = np.concatenate(lanes)
    lo = np.floor(allpts.min(axis=0) - s.margin_m) - 0.5
    hi = np.ceil(allpts.max(axis=0) + s.margin_m) + 0.5
    m = DrivableMap.empty(
        SYNTHETIC,
        (lo[0], lo[1], hi[0], hi[1]),
        s.resolution_m,
        centerlines=tuple(lanes),
        source=f"synthetic:seed={seed}",
    )
    # Coarser segments burn the same area faster: lanes bend gently between 3 m points.
    coarse = [ln[:: max(1, int(s.burn_step_m / s.sample_m))] for ln in lanes]
    coarse = [np.vstack([c, ln[-1:]]) for c, ln in zip(coarse, lanes, strict=True)]
    burn_segments(m, polyline_segments(coarse), s.lane_width_m / 2 + LANE_MARGIN_M)
    for centre, radius in zip(node_xy, junction_m, strict=True):
        burn_segments(m, np.stack([centre, centre])[None], radius)
    if strips:
        burn_segments(m, polyline_segments(strips), s.parking_width_m / 2 + STRIP_MARGIN_M)
    return m


def world_map(seed: int = 0) -> DrivableMap:
    """The drivable raster (and centre lines) of world `seed`: what a scene's `map_ref`
    `synthetic:seed=N` names."""
    return build_world(int(seed)).map
