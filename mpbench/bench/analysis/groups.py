"""Group `per_scene`'s minFDE@6 by `goal_info`'s per-scene goal distances and print a table
(experiment 4 of results/av1_goal_analysis/README.md): in which scenes do the goals help?

Runs in PER_SCENE are labelled PREFIX-sSEED (e.g. st-s0: no goals, stg-s0: goals); seeds of one
prefix are averaged per scene. Groups: all; on the constant-velocity line (a CV-line goal within
2 m of the true end) or off it; "map helps" (a map goal within 2 m, no CV-line goal). The groups
are defined by the true future, so they describe the runs and cannot be used at test time.

    python -m mpbench.bench.analysis.groups GOAL_INFO.json PER_SCENE.json [--json OUT]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from mpbench.core.atomic import atomic_write_text
from mpbench.core.errors import MpbenchError
from mpbench.core.paths import shown_json

#: A goal within this distance (m) of the true end point "holds" it.
NEAR_M = 2
#: Separates a run label's prefix (the variant) from its seed: "stg_flat-s1".
SEED_SEP = "-s"


def read_json(path: Path, what: str) -> dict:
    """The JSON object in `path`; `what` names the script that writes it, for the error."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError) as e:
        raise MpbenchError(f"{path}: cannot read {what} output ({e})") from None


def load(gi_path: Path, ps_path: Path) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """goal_info's per-scene arrays and per_scene's minFDE@6 per run, checked to cover the same
    scenes in the same order."""
    gi = read_json(gi_path, "goal_info")
    ps = read_json(ps_path, "per_scene")
    if "per_scene" not in gi:
        raise MpbenchError(f"{gi_path}: no per-scene arrays (write it with goal_info --per-scene)")
    if "minFDE6" not in ps or "scene_id" not in ps:
        raise MpbenchError(f"{ps_path}: no minFDE6 or scene_id (not a per_scene output)")
    if gi["per_scene"]["scene_id"] != ps["scene_id"]:
        raise MpbenchError(f"{ps_path}: its scenes are not {gi_path}'s (scene_id lists differ)")
    g = {k: np.array(v) for k, v in gi["per_scene"].items() if k != "scene_id"}
    return g, {k: np.array(v) for k, v in ps["minFDE6"].items()}


def run_prefixes(f: dict[str, np.ndarray]) -> list[str]:
    """The variants among the run labels (their prefixes before SEED_SEP), sorted."""
    return sorted({k.rsplit(SEED_SEP, 1)[0] for k in f})


def scene_groups(g: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Boolean scene masks by group name, from goal_info's nearest-goal distances."""
    off = g["cv_line"] > NEAR_M
    return {
        "all": np.ones(len(off), bool),
        "on the CV line (CV-line goal <= 2 m)": ~off,
        "off the CV line (> 2 m)": off,
        "map goal <= 2 m, CV-line goal > 2 m": (g["map"] <= NEAR_M) & off,
    }


def group_rows(g: dict[str, np.ndarray], f: dict[str, np.ndarray]) -> list[dict]:
    """One row per group: its size and share, each prefix's mean minFDE@6 (seed mean, then the
    per-seed values) and the mean distance to the nearest map and CV-line goal."""
    prefixes = run_prefixes(f)
    seeds = {p: [v for k, v in f.items() if k.rsplit(SEED_SEP, 1)[0] == p] for p in prefixes}
    mean = {p: np.mean(seeds[p], axis=0) for p in prefixes}
    rows = []
    for name, m in scene_groups(g).items():
        row = {"group": name, "n": int(m.sum()), "share": float(m.mean())}
        for p in prefixes:
            row[p] = float(mean[p][m].mean())
            row[p + "_seeds"] = [float(v[m].mean()) for v in seeds[p]]
        row["oracle_map_goal"] = float(g["map"][m].mean())
        row["oracle_cv_line_goal"] = float(g["cv_line"][m].mean())
        rows.append(row)
    return rows


def table(rows: list[dict], prefixes: list[str]) -> str:
    """The rows as a Markdown table."""
    hdr = (
        "| group | n | share | "
        + " | ".join(f"{p} minFDE@6" for p in prefixes)
        + " | nearest map goal | nearest CV-line goal |"
    )
    lines = [hdr, "|" + "---|" * (hdr.count("|") - 1)]
    for r in rows:
        cells = [r["group"], str(r["n"]), f"{r['share']:.1%}"]
        for p in prefixes:
            cells.append(f"{r[p]:.2f} ({', '.join(f'{x:.2f}' for x in r[p + '_seeds'])})")
        cells += [f"{r['oracle_map_goal']:.2f}", f"{r['oracle_cv_line_goal']:.2f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m mpbench.bench.analysis.groups", description=__doc__.splitlines()[0]
    )
    ap.add_argument("goal_info", type=Path, help="a goal_info JSON written with --per-scene")
    ap.add_argument("per_scene", type=Path, help="a per_scene JSON over the same scenes")
    ap.add_argument("--json", type=Path, metavar="OUT", help="also write the rows as JSON")
    a = ap.parse_args(argv)
    g, f = load(a.goal_info, a.per_scene)
    rows = group_rows(g, f)
    print(table(rows, run_prefixes(f)))
    if a.json:
        atomic_write_text(a.json, json.dumps(shown_json(rows), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
