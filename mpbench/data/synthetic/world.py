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
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from mpbench.data.synthetic import libm
from mpbench.maps.cities import SYNTHETIC
from mpbench.maps.raster import DrivableMap
from mpbench.maps.rasterize import burn_segments, polyline_segments

STRAIGHT, LEFT, RIGHT = 0, 1, 2  #: connector turn tags
TURN_NAMES = ("straight", "left", "right")
ROAD, CONNECTOR = 0, 1  #: lane kinds
#: How far the drivable area reaches beyond half a lane and half a parking strip, metres.
LANE_MARGIN_M, STRIP_MARGIN_M = 0.25, 0.3


@dataclass(frozen=True)
class WorldSettings:
    grid: int = 6  #: intersections per side
    spacing_m: tuple[float, float] = (100.0, 170.0)  #: distance between grid lines
    jitter_m: float = 8.0  #: random shift of each intersection
    bow_share: float = 0.25  #: roads bent into a curve
    bow_m: tuple[float, float] = (3.0, 10.0)  #: lateral bow of a bent road, metres
    arterial_share: float = 0.4  #: grid lines that are arterials (the rest: local streets)
    arterial_lanes: tuple[float, float, float] = (0.0, 0.6, 0.4)  #: P(1, 2, 3 lanes each way)
    local_lanes: tuple[float, float, float] = (0.65, 0.35, 0.0)
    arterial_limit_ms: tuple[float, float] = (15.0, 20.0)  #: speed limit, drawn per road
    local_limit_ms: tuple[float, float] = (10.0, 13.0)
    lane_width_m: float = 3.5
    parking_share: float = 0.6  #: roads with parking strips on both kerbs
    parking_width_m: float = 2.4
    parking_spacing_m: float = 6.5  #: between parked-car spots
    sidewalk_m: float = 2.5  #: from the kerb (or parking strip) to a pedestrian's path
    trim_extra_m: float = 6.0  #: intersection radius beyond the widest road's half width
    sample_m: float = 1.0  #: lane point spacing
    slot_m: float = 30.0  #: spacing of the slots where moving vehicles are placed
    a_lat_ms2: float = 3.0  #: lateral acceleration that sets curve speed limits
    v_max_ms: float = 30.0
    turn_weights: tuple[float, float, float] = (0.75, 0.125, 0.125)  #: straight, left, right
    signal_share: float = 0.7  #: arterial-local intersections with signals (arterial-arterial:
    #: all); the others have stop signs on the local axis (local-local: on a random axis)
    resolution_m: float = 1.0  #: raster, metres per pixel (Argoverse 1's)
    margin_m: float = 30.0  #: raster border beyond the outermost lane


DEFAULT_WORLD = WorldSettings()


@dataclass(frozen=True, eq=False)
class World:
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
    pts: np.ndarray
    heading: np.ndarray
    vlim: np.ndarray
    off: np.ndarray
    n: np.ndarray
    length: np.ndarray
    ds: np.ndarray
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


def resample(line: np.ndarray, step: float) -> np.ndarray:
    """A polyline (N, 2) resampled to evenly spaced points about `step` metres apart."""
    seg = np.hypot(*np.diff(line, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    k = max(2, int(np.ceil(s[-1] / step)) + 1)
    t = np.linspace(0.0, s[-1], k)
    return np.stack([np.interp(t, s, line[:, 0]), np.interp(t, s, line[:, 1])], axis=1)


def left_normals(line: np.ndarray) -> np.ndarray:
    """Unit left normals (N, 2) of a polyline (N, 2)."""
    d = np.gradient(line, axis=0)
    d /= np.hypot(d[:, 0], d[:, 1])[:, None]
    return np.stack([-d[:, 1], d[:, 0]], axis=1)


def _trim(line: np.ndarray, start_m: float, end_m: float) -> np.ndarray:
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(line, axis=0).T))])
    keep = (s >= start_m) & (s <= s[-1] - end_m)
    return line[keep]


def _hermite(p0, t0, p1, t1, n: int = 40) -> np.ndarray:
    """A cubic from p0 (unit tangent t0) to p1 (tangent t1), (n, 2): a connector's centre line."""
    k = 0.55 * np.hypot(*(p1 - p0))
    u = np.linspace(0.0, 1.0, n)[:, None]
    u3 = libm.power(u, 3)
    h00, h10 = 2 * u3 - 3 * u**2 + 1, u3 - 2 * u**2 + u
    h01, h11 = -2 * u3 + 3 * u**2, u3 - u**2
    return h00 * p0 + h10 * k * t0 + h01 * p1 + h11 * k * t1


def _angle(v: np.ndarray) -> float:
    return float(libm.arctan2(v[1], v[0]))


def _wrap(a: float) -> float:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _speed_limit(line: np.ndarray, a_lat: float, v_max: float) -> np.ndarray:
    """(N,) m/s: sqrt(a_lat / curvature), the curvature taken over ~4 m of a polyline (N, 2)."""
    if len(line) < 3:
        return np.full(len(line), v_max)
    h = np.unwrap(libm.arctan2(*np.diff(line, axis=0).T[::-1]))
    seg = np.hypot(*np.diff(line, axis=0).T)
    w = min(4, len(h) - 1)
    dh = np.abs(h[w:] - h[:-w]) / np.maximum(seg[w:] * w, 1e-6)
    kappa = np.concatenate([np.full(w // 2 + 1, dh[0]), dh, np.full(w - w // 2, dh[-1])])
    return np.minimum(np.sqrt(a_lat / np.maximum(kappa[: len(line)], 1e-6)), v_max)


def _grid(rng: np.random.Generator, s: WorldSettings):
    """Intersection positions (J, 2), the roads (pairs of nodes) of a jittered grid, and each
    road's axis (0: along x, 1: along y) and whether its grid line is an arterial."""
    g = s.grid
    xs = np.concatenate([[0.0], np.cumsum(rng.uniform(*s.spacing_m, g - 1))])
    ys = np.concatenate([[0.0], np.cumsum(rng.uniform(*s.spacing_m, g - 1))])
    xy = np.stack(np.meshgrid(xs, ys, indexing="xy"), axis=-1).reshape(-1, 2)
    xy = xy + rng.uniform(-s.jitter_m, s.jitter_m, xy.shape)
    roads = [(r * g + c, r * g + c + 1) for r in range(g) for c in range(g - 1)]
    roads += [(r * g + c, (r + 1) * g + c) for r in range(g - 1) for c in range(g)]
    arterial = rng.random((2, g)) < s.arterial_share  # [axis, grid line]
    axis = np.array([0 if b - a == 1 else 1 for a, b in roads])
    line = np.array([a // g if b - a == 1 else a % g for a, b in roads])
    return xy, roads, axis, arterial[axis, line]


@functools.lru_cache(maxsize=8)
def build_world(seed: int = 0, settings: WorldSettings = DEFAULT_WORLD) -> World:
    """The world of `seed`: the same lanes, graph and raster on every call and machine."""
    s = settings
    rng = np.random.default_rng([0x5EED, seed])
    node_xy, roads, axis, arterial = _grid(rng, s)
    n_lanes = np.where(
        arterial,
        rng.choice([1, 2, 3], size=len(roads), p=np.asarray(s.arterial_lanes)),
        rng.choice([1, 2, 3], size=len(roads), p=np.asarray(s.local_lanes)),
    )
    limit = np.where(
        arterial,
        rng.uniform(*s.arterial_limit_ms, len(roads)),
        rng.uniform(*s.local_limit_ms, len(roads)),
    )
    parking = rng.random(len(roads)) < s.parking_share
    half = n_lanes * s.lane_width_m + parking * s.parking_width_m
    trim = np.zeros(len(node_xy))
    for (a, b), h in zip(roads, half, strict=True):
        trim[a], trim[b] = max(trim[a], h), max(trim[b], h)
    trim += s.trim_extra_m

    lanes: list[np.ndarray] = []
    kind, turn, end_node, lane_limit, lane_road, lane_rank = [], [], [], [], [], []
    # Per (node, road): the lanes arriving at the node, and those leaving it, inner to outer.
    arriving: dict[tuple[int, int], list[int]] = {}
    leaving: dict[tuple[int, int], list[int]] = {}
    park_xy, park_h, walk_xy, walk_h, strips = [], [], [], [], []
    for r, (a, b) in enumerate(roads):
        pa, pb = node_xy[a], node_xy[b]
        u = np.linspace(0.0, 1.0, int(np.hypot(*(pb - pa)) / 2) + 2)[:, None]
        centre = pa + u * (pb - pa)
        if rng.random() < s.bow_share:
            bow = rng.uniform(*s.bow_m) * rng.choice([-1.0, 1.0])
            centre = centre + bow * np.sin(np.pi * u) * left_normals(centre)
        centre = resample(_trim(centre, trim[a], trim[b]), s.sample_m)
        for direction, (frm, to) in enumerate(((a, b), (b, a))):
            line = centre if direction == 0 else centre[::-1]
            nrm = left_normals(line)
            for k in range(n_lanes[r]):
                lanes.append(line - (k + 0.5) * s.lane_width_m * nrm)
                kind.append(ROAD)
                turn.append(-1)
                end_node.append(to)
                lane_limit.append(limit[r])
                lane_road.append(r)
                lane_rank.append(k)
                arriving.setdefault((to, r), []).append(len(lanes) - 1)
                leaving.setdefault((frm, r), []).append(len(lanes) - 1)
            kerb = n_lanes[r] * s.lane_width_m
            if parking[r]:
                strip = resample(line - (kerb + s.parking_width_m / 2) * nrm, s.parking_spacing_m)
                strips.append(strip)
                park_xy.append(strip[1:-1])
                park_h.append(libm.arctan2(*np.gradient(strip, axis=0).T[::-1])[1:-1])
                kerb += s.parking_width_m
            walk = resample(line - (kerb + s.sidewalk_m) * nrm, 4.0)
            walk_xy.append(walk)
            walk_h.append(libm.arctan2(*np.gradient(walk, axis=0).T[::-1]))
    n_road_lanes = len(lanes)

    # Connectors at each intersection: from every arriving lane to the leaving roads it may take.
    degree = np.bincount(np.array(roads).ravel(), minlength=len(node_xy))
    succ: list[list[int]] = [[] for _ in range(n_road_lanes)]
    for (node, r_in), ins in arriving.items():
        t_in = np.diff(lanes[ins[0]][-2:], axis=0)[0]
        outs = [(r, ls) for (nd, r), ls in leaving.items() if nd == node and r != r_in]
        options: dict[int, list[tuple[int, int]]] = {i: [] for i in ins}
        turns = []
        for _, ls in outs:
            t_out = np.diff(lanes[ls[0]][:2], axis=0)[0]
            dh = _wrap(_angle(t_out) - _angle(t_in))
            tag = STRAIGHT if abs(dh) < np.radians(40) else (LEFT if dh > 0 else RIGHT)
            turns.append((tag, ls))
            if tag == STRAIGHT or degree[node] == 2:
                pairs = [(i, ls[min(k, len(ls) - 1)]) for k, i in enumerate(ins)]
            elif tag == LEFT:
                pairs = [(ins[0], ls[0])]
            else:
                pairs = [(ins[-1], ls[-1])]
            for i, o in pairs:
                options[i].append((o, tag))
        for k, i in enumerate(ins):  # a middle lane with no straight on may turn either way
            if not options[i]:
                options[i] = [(ls[min(k, len(ls) - 1)], tag) for tag, ls in turns]
        for i, opts in options.items():
            for o, tag in opts:
                p0, p1 = lanes[i][-1], lanes[o][0]
                t0 = np.diff(lanes[i][-2:], axis=0)[0]
                t1 = np.diff(lanes[o][:2], axis=0)[0]
                curve = _hermite(p0, t0 / np.hypot(*t0), p1, t1 / np.hypot(*t1))
                lanes.append(resample(curve, s.sample_m))
                kind.append(CONNECTOR)
                turn.append(tag)
                end_node.append(-1)
                lane_limit.append(lane_limit[o])
                lane_road.append(-1)
                lane_rank.append(-1)
                succ[i].append(len(lanes) - 1)
                succ.append([o])

    n = np.array([len(ln) for ln in lanes])
    off = np.concatenate([[0], np.cumsum(n)[:-1]])
    pts = np.concatenate(lanes)
    seg = np.array([np.hypot(*np.diff(ln, axis=0).T).sum() for ln in lanes])
    heading = np.concatenate([libm.arctan2(*np.gradient(ln, axis=0).T[::-1]) for ln in lanes])
    vlim = np.concatenate([_speed_limit(ln, s.a_lat_ms2, s.v_max_ms) for ln in lanes])
    kind_a, turn_a = np.array(kind, np.int8), np.array(turn, np.int8)
    succ_a, succ_p = _successor_table(succ, turn_a, s.turn_weights)

    art = np.zeros((len(node_xy), 2), bool)  # [node, axis]: an arterial crosses it
    for (a, b), ax, is_art in zip(roads, axis, arterial, strict=True):
        art[a, ax] |= is_art
        art[b, ax] |= is_art
    mixed = art[:, 0] != art[:, 1]
    signal = (degree >= 3) & (art.all(1) | (mixed & (rng.random(len(node_xy)) < s.signal_share)))
    # Unsignalised: stop signs on the local axis (between two locals: either).
    minor_axis = np.where(mixed, art[:, 0], rng.integers(0, 2, len(node_xy)))
    stop_sign = np.zeros(len(lanes), bool)
    end_a = np.array(end_node)
    group = np.full(len(lanes), -1, np.int8)
    for i in range(n_road_lanes):
        d = np.diff(lanes[i][-2:], axis=0)[0]
        axis = 0 if abs(d[0]) >= abs(d[1]) else 1
        if signal[end_a[i]]:
            group[i] = axis
        elif degree[end_a[i]] >= 3:
            stop_sign[i] = axis == minor_axis[end_a[i]]
    cycle = rng.uniform(45.0, 90.0, len(node_xy))

    slot_lane, slot_s = [], []
    for i in range(n_road_lanes):
        ss = np.arange(s.slot_m / 2, seg[i] - s.slot_m / 2, s.slot_m)
        slot_lane.append(np.full(len(ss), i))
        slot_s.append(ss)
    slot_lane_a, slot_s_a = np.concatenate(slot_lane), np.concatenate(slot_s)
    slot_xy = pts[off[slot_lane_a] + np.rint(slot_s_a / (seg / (n - 1))[slot_lane_a]).astype(int)]

    junction_m = trim - s.trim_extra_m
    junctions = [(node_xy[j], junction_m[j]) for j in range(len(node_xy))]
    world_map = _raster(lanes, strips, junctions, s, seed)
    return World(
        seed=seed,
        settings=s,
        pts=pts,
        heading=heading,
        vlim=vlim,
        off=off,
        n=n,
        length=seg,
        ds=seg / (n - 1),
        kind=kind_a,
        turn=turn_a,
        limit=np.array(lane_limit),
        succ=succ_a,
        succ_p=succ_p,
        end_node=end_a,
        group=group,
        stop_sign=stop_sign,
        road=np.array(lane_road, np.int64),
        rank=np.array(lane_rank, np.int64),
        node_xy=node_xy,
        signal=signal,
        cycle_s=cycle,
        junction_m=junction_m,
        slot_lane=slot_lane_a,
        slot_s=slot_s_a,
        slot_xy=slot_xy,
        park_xy=np.concatenate(park_xy) if park_xy else np.zeros((0, 2)),
        park_heading=np.concatenate(park_h) if park_h else np.zeros(0),
        strips=tuple(strips),
        walk_xy=np.concatenate(walk_xy),
        walk_heading=np.concatenate(walk_h),
        map=world_map,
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


def _raster(lanes, strips, junctions, s: WorldSettings, seed: int) -> DrivableMap:
    """Lane centre lines burnt with half a lane width; parking strips and the middle of each
    junction (`junctions`: (centre (2,), radius m) pairs) too. Pixel centres lie on
    integer city coordinates, so the Argoverse 1 raster export needs no resampling."""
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
    coarse = [ln[:: max(1, int(3 / s.sample_m))] for ln in lanes]
    coarse = [np.vstack([c, ln[-1:]]) for c, ln in zip(coarse, lanes, strict=True)]
    burn_segments(m, polyline_segments(coarse), s.lane_width_m / 2 + LANE_MARGIN_M)
    for centre, radius in junctions:
        burn_segments(m, np.stack([centre, centre])[None], radius)
    if strips:
        burn_segments(m, polyline_segments(strips), s.parking_width_m / 2 + STRIP_MARGIN_M)
    return m


def world_map(seed: int = 0) -> DrivableMap:
    """The drivable raster (and centre lines) of world `seed`: what a scene's `map_ref`
    `synthetic:seed=N` names."""
    return build_world(int(seed)).map
