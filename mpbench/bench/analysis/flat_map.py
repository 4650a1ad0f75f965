"""All-drivable Argoverse 1 map files (the "flat" goal variant of results/av1_goal_analysis/):
every cell drivable over the scenes' extent, so that the goal points keep their geometry (circle,
±45° cone, weighted farthest-point sampling) but carry no map information. Goals from this map
isolate what a real map's shape adds. Use the folder with `--map av1:DIR`.

    python -m mpbench.bench.analysis.flat_map SOURCE OUT_DIR
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from mpbench.core.errors import MpbenchError
from mpbench.data.sources import load_source
from mpbench.data.synthetic.export import SYN_CITY_ID
from mpbench.maps.av1 import CITY_IDS, write_av1_map
from mpbench.maps.cities import city_code

#: Argoverse 1 map-file ids of the cities a flat map is written for: the real ones and SYN.
FLAT_CITY_IDS = CITY_IDS | {"SYN": SYN_CITY_ID}
#: Margin (m) of drivable cells around the scenes' points, beyond any goal circle.
MARGIN_M = 200
#: Every scene of the source counts towards its city's extent.
SPLIT = "all"


def city_extents(source: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per city code, the (min, max) corner of every valid agent point of the source's scenes."""
    scenes = load_source(source, SPLIT).scenes
    if not scenes:
        raise MpbenchError(f"{source}: no scenes to take the map's extent from")
    by_city: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for s in scenes:
        p = s.xy[s.valid]
        lo, hi = p.min(0), p.max(0)
        c = city_code(s.city)
        a, b = by_city.get(c, (lo, hi))
        by_city[c] = (np.minimum(a, lo), np.maximum(b, hi))
    unknown = sorted(set(by_city) - set(FLAT_CITY_IDS))
    if unknown:
        raise MpbenchError(
            f"{source}: city {', '.join(unknown)} has no Argoverse 1 map id "
            f"(known: {', '.join(FLAT_CITY_IDS)})"
        )
    return by_city


def write_flat_maps(source: str, out: Path) -> dict[str, tuple[int, int]]:
    """Write one all-drivable 1 m raster per city into `out`; each city's raster shape."""
    shapes = {}
    for c, (lo, hi) in city_extents(source).items():
        lo, hi = np.floor(lo - MARGIN_M), np.ceil(hi + MARGIN_M)
        w, h = int(hi[0] - lo[0]), int(hi[1] - lo[1])
        m = np.array([[1.0, 0, -lo[0]], [0, 1.0, -lo[1]], [0, 0, 1.0]])
        write_av1_map(out, c, FLAT_CITY_IDS[c], np.ones((h, w), np.uint8), m)
        shapes[c] = (h, w)
    return shapes


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m mpbench.bench.analysis.flat_map", description=__doc__.splitlines()[0]
    )
    ap.add_argument("source", help="source spec, e.g. synthetic or av1:PATH")
    ap.add_argument("out_dir", type=Path, help="folder the map files are written to")
    a = ap.parse_args(argv)
    for c, shape in write_flat_maps(a.source, a.out_dir).items():
        print(c, shape)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
