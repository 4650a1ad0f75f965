"""The synthetic driving world: a seeded road network, lane-following traffic and its scenes.

- `world`: lanes, lane graph and drivable raster of a world seed (`build_world`, `world_map`).
  Its steps: `roads` (the grid, each road's lanes, parking strips and pedestrian paths) and
  `junctions` (connector lanes, signals and stop signs at intersections).
- `traffic`: the vectorised simulation of lane-following vehicles (`simulate`).
- `scenes`: whole scenes around it, of any length, as a sensor car records them (`make_scenes`).
- `source`: the `synthetic[:agents=N,scenes=M,seed=S,world=W]` data source (`--task` sizes it).
- `exports`: `mpbench data export`, in a real dataset's format:
  - `export`: scenes as Argoverse 1 CSVs, the world's map as Argoverse 1 map files;
  - `export_av2`: scenes as Argoverse 2 scenarios, each with its map archive (`av2_map`).
- `calibration`: the statistics that compare synthetic scenes with real ones.
"""

from mpbench.data.synthetic.scenes import make_scenes
from mpbench.data.synthetic.source import load_synthetic, parse_options
from mpbench.data.synthetic.world import build_world, world_map

__all__ = ["build_world", "load_synthetic", "make_scenes", "parse_options", "world_map"]
