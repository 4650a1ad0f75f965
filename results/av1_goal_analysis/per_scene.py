"""Per-scene minFDE@6 of trained checkpoints on a split, joined with goal_info.py's per-scene
goal distances (experiment 4 of README.md): where do goal points help?

  python per_scene.py --data SOURCE --split val --goal-info GI.json --out FILE.json \
      LABEL=MODEL:CKPT:MAPSPEC ...
Writes per-scene minFDE@6 per label (endpoint error of the best of the 6 modes) and prints
summaries of the goal-minus-no-goal difference by scene group.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from mpbench.contract import HORIZON
from mpbench.data.sources import load_source
from mpbench.maps.provider import open_maps
from mpbench.registry import create_model


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True)
    ap.add_argument("--split", default="val")
    ap.add_argument("--goal-info", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("runs", nargs="+")
    a = ap.parse_args()
    torch.set_num_threads(1)
    gi = json.loads(Path(a.goal_info).read_text())["per_scene"]
    ids = gi["scene_id"]
    scenes = {s.scene_id: s for s in load_source(a.data, a.split).scenes}
    scenes = [scenes[i] for i in ids]
    ends = np.stack([s.xy[s.focal, s.t_obs + HORIZON - 1] for s in scenes])
    out = {"data": a.data, "split": a.split, "scene_id": ids, "runs": {}, "minFDE6": {}}
    for r in a.runs:
        label, spec = r.split("=", 1)
        model, ckpt, mapspec = spec.split(":", 2)
        m = create_model(model, checkpoint=ckpt)
        maps = None if mapspec == "none" else open_maps(mapspec)
        pred = m.predict(scenes, maps)
        fde = np.hypot(*(pred.trajectories[:, :, -1] - ends[:, None]).transpose(2, 0, 1))
        out["runs"][label] = {"model": model, "checkpoint": ckpt, "map": mapspec}
        out["minFDE6"][label] = fde.min(axis=1).tolist()
        print(label, "mean minFDE@6", round(float(fde.min(axis=1).mean()), 3))
    Path(a.out).write_text(json.dumps(out))


if __name__ == "__main__":
    main()
