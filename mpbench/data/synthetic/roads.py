"""The roads of a synthetic world, the first steps of `build_world`.

`draw_network`: a jittered grid of intersections, each road's lane count, speed limit and
parking, and how far from each intersection its roads' lanes stop. `centre_lines`: each road's
centre line, some bowed into a curve. `lay_roads`: along each road, its lanes in both directions
(right-hand traffic, the leftmost beside the centre line), then at each kerb a parking strip
(on some roads) and a pedestrian path. The draws come from the world's one generator in this
order (grid, lane counts, limits, parking, then each road's bow), which keeps a seed's world.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from mpbench.data.synthetic import libm

if TYPE_CHECKING:
    from mpbench.data.synthetic.settings import WorldSettings

ROAD, CONNECTOR = 0, 1  #: lane kinds
NONE = -1  #: a lane attribute that does not apply (a road lane's turn, a connector's road)
LANE_COUNTS = (1, 2, 3)  #: lanes in each direction, drawn with `arterial_lanes`/`local_lanes`
BOW_SIDES = (-1.0, 1.0)  #: a bent road bows to its left or to its right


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


def headings(line: np.ndarray) -> np.ndarray:
    """(N,) rad: the direction of a polyline (N, 2) at each point (central differences)."""
    return libm.arctan2(*np.gradient(line, axis=0).T[::-1])


def _trim(line: np.ndarray, start_m: float, end_m: float) -> np.ndarray:
    """The points of a polyline at least `start_m` from its start and `end_m` from its end."""
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(line, axis=0).T))])
    keep = (s >= start_m) & (s <= s[-1] - end_m)
    return line[keep]


@dataclass(frozen=True, eq=False)
class Network:
    """The grid's J intersections and R roads, with each road's draws.

    node_xy: (J, 2) m; roads: R (a, b) node pairs; axis: (R,) 0 along x, 1 along y; arterial:
    (R,) bool, the road's grid line is an arterial; n_lanes: (R,) lanes in each direction;
    limit: (R,) m/s; parking: (R,) bool, parking strips on both kerbs; degree: (J,) roads meeting
    at each node; trim_m: (J,) m, how far from each node its roads' lanes stop (the widest
    meeting road's half width, plus `trim_extra_m`).
    """

    node_xy: np.ndarray
    roads: list[tuple[int, int]]
    axis: np.ndarray
    arterial: np.ndarray
    n_lanes: np.ndarray
    limit: np.ndarray
    parking: np.ndarray
    degree: np.ndarray
    trim_m: np.ndarray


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


def _trim_radii(n_nodes: int, roads: list[tuple[int, int]], half_m: np.ndarray, extra_m: float):
    """(J,) m: at each node, the largest half width `half_m` (R,) of its roads, plus `extra_m`."""
    trim = np.zeros(n_nodes)
    for (a, b), h in zip(roads, half_m, strict=True):
        trim[a], trim[b] = max(trim[a], h), max(trim[b], h)
    trim += extra_m
    return trim


def draw_network(rng: np.random.Generator, s: WorldSettings) -> Network:
    """The grid, then each road's lane count, speed limit and parking (arterials and local
    streets drawn from their own distributions)."""
    node_xy, roads, axis, arterial = _grid(rng, s)
    n_lanes = np.where(
        arterial,
        rng.choice(LANE_COUNTS, size=len(roads), p=np.asarray(s.arterial_lanes)),
        rng.choice(LANE_COUNTS, size=len(roads), p=np.asarray(s.local_lanes)),
    )
    limit = np.where(
        arterial,
        rng.uniform(*s.arterial_limit_ms, len(roads)),
        rng.uniform(*s.local_limit_ms, len(roads)),
    )
    parking = rng.random(len(roads)) < s.parking_share
    half_m = n_lanes * s.lane_width_m + parking * s.parking_width_m
    return Network(
        node_xy=node_xy,
        roads=roads,
        axis=axis,
        arterial=arterial,
        n_lanes=n_lanes,
        limit=limit,
        parking=parking,
        degree=np.bincount(np.array(roads).ravel(), minlength=len(node_xy)),
        trim_m=_trim_radii(len(node_xy), roads, half_m, s.trim_extra_m),
    )


def centre_lines(rng: np.random.Generator, net: Network, s: WorldSettings) -> list[np.ndarray]:
    """Each road's centre line from node a to node b (a share bowed sideways in a half sine),
    trimmed short of both intersections and resampled at `sample_m`."""
    lines = []
    for a, b in net.roads:
        pa, pb = net.node_xy[a], net.node_xy[b]
        u = np.linspace(0.0, 1.0, int(np.hypot(*(pb - pa)) / s.draft_m) + 2)[:, None]
        centre = pa + u * (pb - pa)
        if rng.random() < s.bow_share:
            bow = rng.uniform(*s.bow_m) * rng.choice(BOW_SIDES)
            centre = centre + bow * np.sin(np.pi * u) * left_normals(centre)
        lines.append(resample(_trim(centre, net.trim_m[a], net.trim_m[b]), s.sample_m))
    return lines


@dataclass
class LaneList:
    """Lanes as they are laid: centre lines and per-lane attributes (`World` says what each is)."""

    lines: list[np.ndarray] = field(default_factory=list)
    kind: list[int] = field(default_factory=list)
    turn: list[int] = field(default_factory=list)
    end_node: list[int] = field(default_factory=list)
    limit: list[float] = field(default_factory=list)
    road: list[int] = field(default_factory=list)
    rank: list[int] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.lines)

    def add(
        self,
        line: np.ndarray,
        kind: int,
        limit: float,
        *,
        turn: int = NONE,
        end_node: int = NONE,
        road: int = NONE,
        rank: int = NONE,
    ) -> int:
        """Append a lane; its id."""
        self.lines.append(line)
        self.kind.append(kind)
        self.turn.append(turn)
        self.end_node.append(end_node)
        self.limit.append(limit)
        self.road.append(road)
        self.rank.append(rank)
        return len(self.lines) - 1


@dataclass
class Kerbside:
    """What lies beyond the lanes: parking strips (centre lines, (N_i, 2) each) and the spots
    along them, and the pedestrian paths; per road direction, concatenated by `World`."""

    strips: list[np.ndarray] = field(default_factory=list)
    park_xy: list[np.ndarray] = field(default_factory=list)
    park_heading: list[np.ndarray] = field(default_factory=list)
    walk_xy: list[np.ndarray] = field(default_factory=list)
    walk_heading: list[np.ndarray] = field(default_factory=list)


@dataclass(frozen=True, eq=False)
class LaidRoads:
    """The road lanes and kerbsides of a world. arriving, leaving: per (node, road), the lanes
    of the road that arrive at (leave) the node, inner to outer."""

    lanes: LaneList
    arriving: dict[tuple[int, int], list[int]]
    leaving: dict[tuple[int, int], list[int]]
    kerbside: Kerbside


def _lay_kerbside(
    side: Kerbside, line: np.ndarray, nrm: np.ndarray, kerb_m, parking: bool, s: WorldSettings
) -> None:
    """Beyond the kerb `kerb_m` to the right of `line` (left normals `nrm`): a parking strip
    with its spots if `parking`, then a pedestrian path `sidewalk_m` further out."""
    if parking:
        strip = resample(line - (kerb_m + s.parking_width_m / 2) * nrm, s.parking_spacing_m)
        side.strips.append(strip)
        side.park_xy.append(strip[1:-1])
        side.park_heading.append(headings(strip)[1:-1])
        kerb_m += s.parking_width_m
    walk = resample(line - (kerb_m + s.sidewalk_m) * nrm, s.walk_spacing_m)
    side.walk_xy.append(walk)
    side.walk_heading.append(headings(walk))


def lay_roads(net: Network, centres: list[np.ndarray], s: WorldSettings) -> LaidRoads:
    """Along each road (centre lines `centres`), in each direction: its lanes, `lane_width_m`
    apart to the right of the centre line, then its kerbside."""
    lanes, side = LaneList(), Kerbside()
    arriving: dict[tuple[int, int], list[int]] = {}
    leaving: dict[tuple[int, int], list[int]] = {}
    for r, ((a, b), centre) in enumerate(zip(net.roads, centres, strict=True)):
        for frm, to, line in ((a, b, centre), (b, a, centre[::-1])):
            nrm = left_normals(line)
            for k in range(net.n_lanes[r]):
                lane = line - (k + 0.5) * s.lane_width_m * nrm
                i = lanes.add(lane, ROAD, net.limit[r], end_node=to, road=r, rank=k)
                arriving.setdefault((to, r), []).append(i)
                leaving.setdefault((frm, r), []).append(i)
            kerb_m = net.n_lanes[r] * s.lane_width_m
            _lay_kerbside(side, line, nrm, kerb_m, net.parking[r], s)
    return LaidRoads(lanes, arriving, leaving, side)
