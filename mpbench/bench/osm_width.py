"""Measurement behind the OpenStreetMap road half-width: coverage against looseness.

A road graph has no widths, so `mpbench.maps.osm` buffers every road by one half-width. Too
narrow, and real vehicles drive off the "drivable" area; too wide, and the map marks everything
drivable and says nothing. For each half-width this reports, over the real Argoverse 1 sample:
the share of focal-agent points (observed and future) inside the drivable area, and the share of
the map marked drivable, both over each city's whole raster and within 50 m of each focal agent
(the neighbourhood the goal points sample from).

    python -m mpbench.bench.osm_width --data ../shared/data/argoverse1/av1-sample.tar.xz \
        --maps ../shared/data/osm/argoverse-navmap --out results/osm_width
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import numpy as np
from tabulate import tabulate

from mpbench.bench import bench_command, publish
from mpbench.data.sources import load_source
from mpbench.maps.osm import DEFAULT_HALF_WIDTH_M, list_osm_graphs, load_osm_map
from mpbench.maps.provider import MapSet

HALF_WIDTHS_M = (2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0, 12.0)
NEIGHBOURHOOD_M = 50.0


def measure(data: str, maps: Path) -> list[dict]:
    scenes = load_source(data).scenes
    rows = []
    for hw in HALF_WIDTHS_M:
        mapset = MapSet(f"osm hw={hw}", [load_osm_map(f, hw) for f in list_osm_graphs(maps)])
        inside = points = 0
        local = []
        for s in scenes:
            m = mapset.lookup(s).map
            if m is None:
                continue
            f = s.focal
            pts = s.xy[f][s.valid[f]]
            inside += int(m.contains(pts).sum())
            points += len(pts)
            local.append(m.crop(s.frame().origin, NEIGHBOURHOOD_M).drivable_share())
        rows.append(
            {
                "half_width_m": hw,
                "focal_points_inside": inside / points,
                "drivable_share_city": float(np.mean([m.drivable_share() for m in mapset.maps])),
                "drivable_share_50m": float(np.mean(local)),
                "scenes": len(local),
            }
        )
    return rows


def knee(rows: list[dict]) -> float:
    """The widest half-width whose step up from the previous one still gains at least as many
    focal points inside (share) as it adds drivable area within 50 m (share): the default rule."""
    best = rows[0]["half_width_m"]
    for prev, r in itertools.pairwise(rows):
        gain = r["focal_points_inside"] - prev["focal_points_inside"]
        cost = r["drivable_share_50m"] - prev["drivable_share_50m"]
        if cost > 0 and gain / cost >= 1.0:
            best = r["half_width_m"]
    return best


def render(rows: list[dict]) -> str:
    chosen = knee(rows)
    table = [
        (
            f"{r['half_width_m']:g}"
            + (" (default)" if r["half_width_m"] == DEFAULT_HALF_WIDTH_M else ""),
            f"{r['focal_points_inside']:.1%}",
            f"{r['drivable_share_50m']:.1%}",
            f"{r['drivable_share_city']:.1%}",
        )
        for r in rows
    ]
    head = ["half-width, m", "focal points inside", "drivable within 50 m", "drivable, city"]
    return (
        "# OpenStreetMap road half-width: coverage against looseness\n\n"
        f"{rows[0]['scenes']:,} real Argoverse 1 scenes; focal-agent points, observed and "
        "future.\n\n"
        f"Rule: the widest half-width whose last metre still adds at least as much to the share of "
        f"focal points inside as to the drivable share within {NEIGHBOURHOOD_M:g} m. It gives "
        f"**{chosen:g} m**; the default in `mpbench.maps.osm` is {DEFAULT_HALF_WIDTH_M:g} m.\n\n"
        + tabulate(table, headers=head, tablefmt="github")
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True, help="Argoverse 1 source, e.g. av1:PATH or a path")
    p.add_argument("--maps", type=Path, required=True, help="the argoverse-navmap folder")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    data = args.data if ":" in args.data else f"av1:{args.data}"
    command = bench_command(__spec__.name, argv)
    print(publish(args.out, command, lambda: measure(data, args.maps), render))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
