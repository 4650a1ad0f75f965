"""All-drivable Argoverse 1 map files (experiment 6 of README.md): every cell drivable over the
scenes' extent, so that the goal points keep their geometry (circle, ±45° cone, weighted
farthest-point sampling) but carry no map information. Use with `--map av1:DIR`.

  python flat_map.py SOURCE OUT_DIR
"""

import sys

import numpy as np

from mpbench.data.sources import load_source
from mpbench.maps.av1 import write_av1_map
from mpbench.maps.cities import city_code

CITY_IDS = {"PIT": 10314, "MIA": 10316, "SYN": 10000}
scenes = load_source(sys.argv[1], "all").scenes
by_city = {}
for s in scenes:
    p = s.xy[s.valid]
    lo, hi = p.min(0), p.max(0)
    c = city_code(s.city)
    a, b = by_city.get(c, (lo, hi))
    by_city[c] = (np.minimum(a, lo), np.maximum(b, hi))
for c, (lo, hi) in by_city.items():
    lo, hi = np.floor(lo - 200), np.ceil(hi + 200)
    w, h = int(hi[0] - lo[0]), int(hi[1] - lo[1])
    m = np.array([[1.0, 0, -lo[0]], [0, 1.0, -lo[1]], [0, 0, 1.0]])
    write_av1_map(sys.argv[2], c, CITY_IDS[c], np.ones((h, w), np.uint8), m)
    print(c, (h, w))
