"""A coarse synthetic map as Argoverse 1 map files (the "dilated" goal variant of
results/av1_goal_analysis/): the synthetic world's exact drivable raster dilated by a disk of K
metres. A coarse map in a world whose map is known tells whether map quality limits the goals.
K = 0 writes the exact map, a check that the av1 backend reproduces `--map auto`. Use with
`--data synthetic --map av1:DIR`.

    python -m mpbench.bench.analysis.coarse_synthetic_map K OUT_DIR
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.ndimage import binary_dilation

from mpbench.core.errors import MpbenchError
from mpbench.data.synthetic.export import SYN_CITY_ID, av1_map_transform
from mpbench.data.synthetic.world import build_world
from mpbench.maps.av1 import write_av1_map

#: The synthetic world whose map is coarsened: the default sources' world.
WORLD_SEED = 0


def dilate(raster: np.ndarray, radius_px: int) -> np.ndarray:
    """`raster` dilated by a disk of `radius_px` cells (unchanged for 0)."""
    if radius_px <= 0:
        return raster
    yy, xx = np.mgrid[-radius_px : radius_px + 1, -radius_px : radius_px + 1]
    return binary_dilation(raster, structure=(xx**2 + yy**2) <= radius_px * radius_px)


def write_coarse_map(k_m: float, out: Path) -> tuple[float, float]:
    """Write the world's raster dilated by `k_m` metres into `out`; the drivable share before
    and after."""
    if not k_m >= 0:
        raise MpbenchError(f"K: the dilation must be 0 or more metres, got {k_m}")
    m = build_world(WORLD_SEED).map
    raster = dilate(m.raster, round(k_m / m.resolution))
    write_av1_map(out, m.city, SYN_CITY_ID, raster, av1_map_transform(WORLD_SEED))
    return float(m.raster.mean()), float(raster.mean())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m mpbench.bench.analysis.coarse_synthetic_map",
        description=__doc__.splitlines()[0],
    )
    ap.add_argument("k", type=float, metavar="K", help="dilation radius, metres")
    ap.add_argument("out_dir", type=Path, help="folder the map files are written to")
    a = ap.parse_args(argv)
    before, after = write_coarse_map(a.k, a.out_dir)
    print(f"dilated {a.k} m: drivable share {before:.3f} -> {after:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
