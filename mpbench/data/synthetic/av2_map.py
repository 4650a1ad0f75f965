"""The synthetic world's map as Argoverse 2 map archives, one per scene, as the real scenarios ship.

A real scenario's `log_map_archive_<id>.json` holds the map around that scenario only:
`drivable_areas` (id -> {"area_boundary": [{x, y, z}, ...], "id"}: simple polygons, cut from the
city's drivable area along a 30 m grid, the first vertex not repeated), `lane_segments` (id ->
centre line, left and right boundaries, lane marks, neighbours, predecessors, successors,
`is_intersection`, `lane_type`) and `pedestrian_crossings`. Here the drivable area is the world's
own (its lanes widened as the raster burns them, the parking strips, a disc at each junction),
cut to the scene's neighbourhood (`archive_box`) and into pieces without holes (a polygon with a
hole, a city block, would read as filled); the lane segments are the world's lanes that reach
into the box, whole. Coordinates are rounded to the centimetre, as the real files'; the world is
flat (z = 0); it has no crossings (`pedestrian_crossings` is empty).
"""

from __future__ import annotations

import functools
import json

import numpy as np
import shapely

from mpbench.core.scene import Scene
from mpbench.data.synthetic.world import (
    CONNECTOR,
    LANE_MARGIN_M,
    STRIP_MARGIN_M,
    World,
    build_world,
    left_normals,
)

GRID_M = 30.0  #: the real archives' drivable areas end on a grid of this spacing
CONTEXT_M = 80.0  #: the box reaches this far beyond the focal agent's and the AV's tracks
SIMPLIFY_M = 0.05  #: polylines and polygons are simplified to within this of the world's
MIN_AREA_M2 = 0.5  #: slivers of a cut smaller than this are dropped
DIGITS = 2  #: centimetres, as the real archives
LANE_TYPE = "VEHICLE"
#: Lane marks: between the two directions of a road, between lanes of one direction, at the kerb.
CENTRE_MARK, LANE_MARK, KERB_MARK, NO_MARK = (
    "DOUBLE_SOLID_YELLOW",
    "DASHED_WHITE",
    "SOLID_WHITE",
    "NONE",
)


def archive_box(scene: Scene) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1) metres: the focal agent's and the AV's tracks with CONTEXT_M around
    them, widened to the GRID_M grid."""
    keep = [scene.focal] + ([scene.av] if scene.av >= 0 else [])
    xy = scene.xy[keep][scene.valid[keep]]
    lo = np.floor((xy.min(axis=0) - CONTEXT_M) / GRID_M) * GRID_M
    hi = np.ceil((xy.max(axis=0) + CONTEXT_M) / GRID_M) * GRID_M
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def map_archive_json(world: World, box: tuple[float, float, float, float]) -> str:
    """The Argoverse 2 map archive of `world` within `box` (x0, y0, x1, y1), as the JSON text
    `json.dumps` writes (the real archives' layout); lane segments are encoded once per world."""
    areas = {}
    for k, ring in enumerate(_hole_free(shapely.clip_by_rect(drivable_area(world.seed), *box))):
        areas[str(k + 1)] = {"area_boundary": _points(_open_ring(ring)), "id": k + 1}
    segments = _lane_segment_json(world.seed)
    lanes = ", ".join(f'"{i}": {segments[i]}' for i in _lanes_in(world, box))
    return (
        f'{{"drivable_areas": {json.dumps(areas)}, "lane_segments": {{{lanes}}}, '
        '"pedestrian_crossings": {}}'
    )


@functools.lru_cache(maxsize=4)
def drivable_area(world_seed: int) -> shapely.Geometry:
    """The drivable area of world `world_seed` as one (multi)polygon: what its raster burns."""
    world = build_world(world_seed)
    s = world.settings
    lanes = shapely.linestrings(world.pts, indices=np.repeat(np.arange(world.n_lanes), world.n))
    parts = [shapely.buffer(lanes, s.lane_width_m / 2 + LANE_MARGIN_M, quad_segs=4)]
    parts.append(shapely.buffer(shapely.points(world.node_xy), world.junction_m, quad_segs=8))
    if world.strips:
        sizes = [len(x) for x in world.strips]
        strips = shapely.linestrings(
            np.concatenate(world.strips), indices=np.repeat(np.arange(len(sizes)), sizes)
        )
        parts.append(shapely.buffer(strips, s.parking_width_m / 2 + STRIP_MARGIN_M, quad_segs=4))
    area = shapely.union_all(np.concatenate(parts))
    return shapely.simplify(area, SIMPLIFY_M)


def _hole_free(geom: shapely.Geometry) -> list[np.ndarray]:
    """Exterior rings (N, 2) of pieces of `geom` that cover it and have no holes: a polygon with
    holes is cut in two by a vertical line through one of them until none has any."""
    pending = [g for g in shapely.get_parts(geom) if isinstance(g, shapely.Polygon)]
    rings = []
    while pending:
        poly = pending.pop()
        if poly.area < MIN_AREA_M2:
            continue
        if not poly.interiors:
            rings.append(np.asarray(poly.exterior.coords)[:-1])
            continue
        x = shapely.Polygon(poly.interiors[0]).representative_point().x
        x0, y0, x1, y1 = poly.bounds
        for half in (
            shapely.clip_by_rect(poly, x0, y0, x, y1),
            shapely.clip_by_rect(poly, x, y0, x1, y1),
        ):
            pending += [g for g in shapely.get_parts(half) if isinstance(g, shapely.Polygon)]
    return rings


def _open_ring(ring: np.ndarray) -> np.ndarray:
    """A ring (N, 2) rounded as it is written, without repeated points (the first included)."""
    r = np.round(ring, DIGITS)
    keep = np.any(r != np.roll(r, 1, axis=0), axis=1)
    return r[keep]


def _points(line: np.ndarray) -> list[dict]:
    """A polyline (N, 2) as the archives' [{x, y, z}, ...], to the centimetre, z = 0."""
    return [{"x": x, "y": y, "z": 0.0} for x, y in np.round(line, DIGITS).tolist()]


def _simplified(line: np.ndarray) -> np.ndarray:
    return shapely.get_coordinates(shapely.simplify(shapely.LineString(line), SIMPLIFY_M))


def _lanes_in(world: World, box: tuple[float, float, float, float]) -> np.ndarray:
    """Ids of the lanes with a centre-line point inside `box`, ascending."""
    x0, y0, x1, y1 = box
    p = world.pts
    hit = (p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)
    return np.unique(_lane_of_point(world.seed)[hit])


@functools.lru_cache(maxsize=4)
def _lane_of_point(world_seed: int) -> np.ndarray:
    """(M,) the lane of each of world `world_seed`'s centre-line points."""
    world = build_world(world_seed)
    return np.repeat(np.arange(world.n_lanes), world.n)


@functools.lru_cache(maxsize=4)
def _lane_segment_json(world_seed: int) -> list[str]:
    """Every lane segment of world `world_seed` (`lane_segments`) as JSON text."""
    return [json.dumps(seg) for seg in lane_segments(world_seed)]


def lane_segments(world_seed: int) -> list[dict]:
    """Every lane of world `world_seed` as an Argoverse 2 lane segment (its id: the lane's index).

    Boundaries lie half a lane width either side of the centre line; a road lane's left
    neighbour is the next lane towards the road's centre line, going the same way."""
    world = build_world(world_seed)
    half = world.settings.lane_width_m / 2
    by_place = {
        (r, e, k): i
        for i, (r, e, k) in enumerate(zip(world.road, world.end_node, world.rank, strict=True))
        if r >= 0
    }
    preds: list[list[int]] = [[] for _ in range(world.n_lanes)]
    for i, row in enumerate(world.succ):
        for j in row[row >= 0]:
            preds[j].append(i)
    out = []
    for i in range(world.n_lanes):
        centre = world.lane(i)
        nrm = left_normals(centre)
        road, end, rank = world.road[i], world.end_node[i], world.rank[i]
        left = by_place.get((road, end, rank - 1)) if road >= 0 else None
        right = by_place.get((road, end, rank + 1)) if road >= 0 else None
        if world.kind[i] == CONNECTOR:
            left_mark = right_mark = NO_MARK
        else:
            left_mark = LANE_MARK if left is not None else CENTRE_MARK
            right_mark = LANE_MARK if right is not None else KERB_MARK
        succ = world.succ[i]
        out.append(
            {
                "centerline": _points(_simplified(centre)),
                "id": i,
                "is_intersection": bool(world.kind[i] == CONNECTOR),
                "lane_type": LANE_TYPE,
                "left_lane_boundary": _points(_simplified(centre + half * nrm)),
                "left_lane_mark_type": left_mark,
                "left_neighbor_id": left,
                "predecessors": sorted(preds[i]),
                "right_lane_boundary": _points(_simplified(centre - half * nrm)),
                "right_lane_mark_type": right_mark,
                "right_neighbor_id": right,
                "successors": [int(j) for j in succ[succ >= 0]],
            }
        )
    return out
