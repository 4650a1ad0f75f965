"""Coarsened copies of the synthetic world's map, as Argoverse 1 map files (experiment 5 of
README.md): the exact drivable raster dilated by a disk of K metres (K=0: the exact map, a check
that the av1 backend reproduces `--map auto`). Use with `--data synthetic --map av1:DIR`.

  python coarse_synthetic_map.py K OUT_DIR
"""

import sys

import numpy as np
from scipy.ndimage import binary_dilation

from mpbench.data.synthetic.export import SYN_CITY_ID, av1_map_transform
from mpbench.data.synthetic.world import build_world
from mpbench.maps.av1 import write_av1_map

k = float(sys.argv[1])
m = build_world(0).map
r = round(k / m.resolution)
raster = m.raster
if r > 0:
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    raster = binary_dilation(raster, structure=(xx**2 + yy**2) <= r * r)
write_av1_map(sys.argv[2], m.city, SYN_CITY_ID, raster, av1_map_transform(0))
print(f"dilated {k} m: drivable share {m.raster.mean():.3f} -> {raster.mean():.3f}")
