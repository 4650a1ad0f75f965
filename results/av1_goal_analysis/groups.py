"""Group per_scene.py's minFDE@6 by goal_info.py's per-scene goal distances and print a table.

  python groups.py GOAL_INFO.json PER_SCENE.json [--json OUT]
Labels in PER_SCENE named st-sN (no goals) and stg-sN (goals): seeds averaged per scene.
Groups: all; "off the line" (true end > 2 m from every constant-velocity-line goal) vs on it;
"map helps" (map goal within 2 m and CV line goal not) ; lateral offset of the true end point.
"""

import json
import sys
from pathlib import Path

import numpy as np

gi = json.loads(Path(sys.argv[1]).read_text())
ps = json.loads(Path(sys.argv[2]).read_text())
assert gi["per_scene"]["scene_id"] == ps["scene_id"]
g = {k: np.array(v) for k, v in gi["per_scene"].items() if k != "scene_id"}
f = {k: np.array(v) for k, v in ps["minFDE6"].items()}
prefixes = sorted({k.rsplit("-s", 1)[0] for k in f})
mean = {
    p: np.mean([v for k, v in f.items() if k.rsplit("-s", 1)[0] == p], axis=0) for p in prefixes
}
seeds = {p: [v for k, v in f.items() if k.rsplit("-s", 1)[0] == p] for p in prefixes}
off = g["cv_line"] > 2
helps = (g["map"] <= 2) & (g["cv_line"] > 2)
groups = {
    "all": np.ones(len(off), bool),
    "on the CV line (CV-line goal <= 2 m)": ~off,
    "off the CV line (> 2 m)": off,
    "map goal <= 2 m, CV-line goal > 2 m": helps,
}
rows = []
for name, m in groups.items():
    row = {"group": name, "n": int(m.sum()), "share": float(m.mean())}
    for p in prefixes:
        row[p] = float(mean[p][m].mean())
        row[p + "_seeds"] = [float(v[m].mean()) for v in seeds[p]]
    row["oracle_map_goal"] = float(g["map"][m].mean())
    row["oracle_cv_line_goal"] = float(g["cv_line"][m].mean())
    rows.append(row)
hdr = (
    "| group | n | share | "
    + " | ".join(f"{p} minFDE@6" for p in prefixes)
    + " | nearest map goal | nearest CV-line goal |"
)
print(hdr)
print("|" + "---|" * (hdr.count("|") - 1))
for r in rows:
    cells = [r["group"], str(r["n"]), f"{r['share']:.1%}"]
    cells += [f"{r[p]:.2f} ({', '.join(f'{x:.2f}' for x in r[p + '_seeds'])})" for p in prefixes]
    cells += [f"{r['oracle_map_goal']:.2f}", f"{r['oracle_cv_line_goal']:.2f}"]
    print("| " + " | ".join(cells) + " |")
if "--json" in sys.argv:
    Path(sys.argv[sys.argv.index("--json") + 1]).write_text(json.dumps(rows, indent=1))
