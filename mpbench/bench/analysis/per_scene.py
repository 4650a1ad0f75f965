"""Per-scene minFDE@6 of trained checkpoints on a split, over the scenes of a `goal_info` output
(experiment 4 of results/av1_goal_analysis/README.md): the input of `groups`, which asks where
the goal points help.

    python -m mpbench.bench.analysis.per_scene --data SOURCE --split val --goal-info GI.json \\
        --out FILE.json LABEL=MODEL:CKPT:MAPSPEC ...

Writes, per label, each scene's minFDE@6 (the end-point error of the best of the 6 modes) and
prints each label's mean. Label runs PREFIX-sSEED (st-s0, stg-s0) for `groups` to average seeds.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mpbench.core.atomic import atomic_write_text
from mpbench.core.errors import MpbenchError
from mpbench.core.paths import shown_json
from mpbench.core.task import DEFAULT_TASK
from mpbench.data.sources import load_source
from mpbench.maps.provider import open_maps
from mpbench.models.registry import create_model

RUN_FORMAT = "LABEL=MODEL:CKPT:MAPSPEC"
#: Future steps to the true end point: the default (Argoverse 1) task's horizon, 3 s, at which
#: the checkpoints of this analysis predict (the contract's former `HORIZON`).
HORIZON = DEFAULT_TASK.horizon


@dataclass(frozen=True)
class Run:
    """One checkpoint to score: its label in the output, model name, checkpoint and map spec
    ("none" for no maps)."""

    label: str
    model: str
    checkpoint: str
    map: str

    @classmethod
    def parse(cls, text: str) -> Run:
        label, eq, spec = text.partition("=")
        parts = spec.split(":", 2)
        if not eq or not label or len(parts) != 3 or not all(parts):
            raise MpbenchError(f"run {text!r}: expected {RUN_FORMAT}")
        return cls(label, *parts)


def scenes_of(data: str, split: str, gi_path: Path) -> tuple[list[str], list]:
    """The scene ids of goal_info's per-scene arrays, and those scenes from the source."""
    try:
        ids = json.loads(Path(gi_path).read_text())["per_scene"]["scene_id"]
    except (OSError, ValueError, KeyError) as e:
        raise MpbenchError(f"{gi_path}: no per-scene scene ids from goal_info ({e!r})") from None
    by_id = {s.scene_id: s for s in load_source(data, split).scenes}
    missing = [i for i in ids if i not in by_id]
    if missing:
        raise MpbenchError(
            f"{gi_path}: {len(missing)} of its scenes are not in {data} {split}"
            f" (first: {missing[0]})"
        )
    return ids, [by_id[i] for i in ids]


def min_fde(run: Run, scenes: list, ends: np.ndarray) -> np.ndarray:
    """(S,) the minFDE@6 of `run`'s checkpoint per scene."""
    m = create_model(run.model, checkpoint=run.checkpoint)
    maps = None if run.map == "none" else open_maps(run.map)
    pred = m.predict(scenes, maps)
    fde = np.hypot(*(pred.trajectories[:, :, -1] - ends[:, None]).transpose(2, 0, 1))
    return fde.min(axis=1)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m mpbench.bench.analysis.per_scene", description=__doc__.splitlines()[0]
    )
    ap.add_argument("--data", required=True, help="source spec, e.g. synthetic or av1:PATH")
    ap.add_argument("--split", default="val")
    ap.add_argument("--goal-info", required=True, type=Path, help="goal_info JSON (--per-scene)")
    ap.add_argument("--out", required=True, type=Path, help="the JSON file written")
    ap.add_argument("runs", nargs="+", metavar=RUN_FORMAT)
    a = ap.parse_args(argv)
    runs = [Run.parse(r) for r in a.runs]
    import torch  # lazily: `--help` and a bad run spec need no torch

    torch.set_num_threads(1)
    ids, scenes = scenes_of(a.data, a.split, a.goal_info)
    ends = np.stack([s.xy[s.focal, s.t_obs + HORIZON - 1] for s in scenes])
    out = {"data": a.data, "split": a.split, "scene_id": ids, "runs": {}, "minFDE6": {}}
    for r in runs:
        fde = min_fde(r, scenes, ends)
        out["runs"][r.label] = {"model": r.model, "checkpoint": r.checkpoint, "map": r.map}
        out["minFDE6"][r.label] = fde.tolist()
        print(r.label, "mean minFDE@6", round(float(fde.mean()), 3))
    atomic_write_text(a.out, json.dumps(shown_json(out)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
