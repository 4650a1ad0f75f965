"""OpenStreetMap road graphs of the Argoverse 1 cities as drivable areas.

`../shared/data/osm/argoverse-navmap/maps/{PIT,MIA}.json` hold road-level navigation graphs already
in the Argoverse 1 city frames, in networkx's adjacency JSON. A road graph has no widths, so every
edge is buffered by one road half-width: the default is chosen from measurement on the real sample
(`python -m mpbench.bench.osm_width`, results/osm_width/), trading the share of focal-agent points
inside the drivable area against the share of the map marked drivable.

The graph is directed (a two-way road is an edge each way, a one-way road one edge), and its
edges run along the roads' centres: they are the map's centre lines (`road_centerlines`), one
polyline per direction of travel, chained through the nodes where a road simply continues. They
are road centres, not lane centres: a two-way road's two lines coincide, told apart by their
direction only, and a multi-lane road has one line per direction.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
from networkx.readwrite import json_graph

from mpbench.core.errors import DataError
from mpbench.maps.cities import city_code
from mpbench.maps.raster import DrivableMap
from mpbench.maps.rasterize import burn_segments

#: Road half-width, metres: see results/osm_width/ for the measurement behind it.
DEFAULT_HALF_WIDTH_M = 6.0
RESOLUTION_M = 0.5  #: metres per pixel
MARGIN_M = 20.0  #: raster margin beyond the outermost node, metres


def list_osm_graphs(folder: Path) -> list[Path]:
    """The `{CITY}.json` graphs in `folder` or its `maps/` subfolder."""
    folder = Path(folder)
    if not folder.exists():
        raise DataError(str(folder), "not found", "no such map folder")
    if folder.is_file():
        return [folder]
    files = sorted(folder.glob("*.json")) or sorted((folder / "maps").glob("*.json"))
    if not files:
        raise DataError(str(folder), "no map files", "no {CITY}.json road graphs here or in maps/")
    return files


def road_segments(path: Path) -> np.ndarray:
    """The graph's roads as (S, 2, 2) float64 segments, city frame; each road once."""
    graph, xy = _graph(path)
    pairs = {tuple(sorted((u, v))) for u, v in graph.edges() if u != v}
    if not pairs:
        raise DataError(str(path), "empty map", "the road graph has no edges")
    segs = np.array([[xy[u], xy[v]] for u, v in sorted(pairs)], np.float64)
    if not np.isfinite(segs).all():
        raise DataError(str(path), "corrupt map", "non-finite node coordinates")
    return segs


def _graph(path: Path):
    """(the directed graph, node -> (x, y)); DataError naming the file if it is not one."""
    try:
        data = json.loads(Path(path).read_bytes())
        graph = json_graph.adjacency_graph(data)
        xy = {n: (float(a["x"]), float(a["y"])) for n, a in graph.nodes(data=True)}
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
        reason = (str(e).splitlines() or [type(e).__name__])[0]
        raise DataError(
            str(path), "corrupt map", f"not a networkx adjacency road graph: {reason}"
        ) from None
    return graph, xy


def _through(graph, u, v):
    """The edge a chain continues on after (u, v): (v, w) where w is v's one successor other
    than u and u is v's one predecessor other than w (the road just goes on); None at a
    junction, a dead end or a turn-around."""
    succ = [w for w in graph.successors(v) if w not in (u, v)]
    if len(succ) != 1:
        return None
    pred = [p for p in graph.predecessors(v) if p not in (succ[0], v)]
    return (v, succ[0]) if pred == [u] else None


def road_centerlines(path: Path) -> tuple[np.ndarray, ...]:
    """The graph's directed edges chained into polylines (N_i, 2) float64, city frame, each in
    its direction of travel: a chain runs from a junction (or dead end) to the next; a closed
    loop without junctions is one chain starting anywhere on it."""
    graph, xy = _graph(path)
    edges = [(u, v) for u, v in graph.edges() if u != v]
    nxt = {e: _through(graph, *e) for e in edges}
    continued = {n for n in nxt.values() if n is not None}
    used: set = set()
    lines = []
    for start in [e for e in edges if e not in continued] + edges:
        if start in used:
            continue
        chain, e = [start[0]], start
        while e is not None and e not in used:
            used.add(e)
            chain.append(e[1])
            e = nxt[e]
        lines.append(np.array([xy[n] for n in chain], np.float64))
    return tuple(lines)


def load_osm_map(
    path: Path, half_width: float = DEFAULT_HALF_WIDTH_M, resolution: float = RESOLUTION_M
) -> DrivableMap:
    """One city's road graph buffered by `half_width` metres, rasterised at `resolution`, with
    its edges as centre lines (`road_centerlines`)."""
    if not half_width > 0:
        raise DataError(str(path), "bad road width", f"road half-width {half_width} m: must be > 0")
    segs = road_segments(path)
    pts = segs.reshape(-1, 2)
    pad = MARGIN_M + half_width
    lo, hi = pts.min(axis=0) - pad, pts.max(axis=0) + pad
    m = DrivableMap.empty(
        city_code(Path(path).stem),
        (lo[0], lo[1], hi[0], hi[1]),
        resolution,
        source=f"osm:{path} (half-width {half_width:g} m)",
    )
    burn_segments(m, segs, half_width)
    return replace(m, centerlines=road_centerlines(path))
