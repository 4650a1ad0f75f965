"""Why the VectorNet-style baseline loses to nearest neighbour: an ablation, one variant a row.

Each variant trains `vectornet` with `mpbench train`'s loop on the synthetic world's train split
(the first `--max-scenes`), selects its epoch on val, and is scored on test (never seen by the
selection): minFDE@6, MR@6, FDE@1 and the mode ranking's top-1 accuracy, with the share of its
moving modes that point sideways or backwards in the focal frame (at the last step: |angle| in
45-135 degrees, and over 135). The variants switch one suspected cause at a time against the
shipped recipe (`BASE`), then all fixes together:

    python -m mpbench.bench.vectornet_ablation --out results/vectornet_ablation

writes `ablation.md` and `ablation.json` (each row with its settings, the command and the
environment); checkpoints go to `--work` (default a temporary folder, deleted).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from mpbench.core.task import DEFAULT_TASK

#: The recipe the shipped checkpoint was trained with: the paper's loss, every augmentation.
BASE = {"delta": 0.0}


@dataclass(frozen=True)
class Variant:
    name: str
    what: str
    model_args: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)  #: TrainSettings fields over BASE


#: The model options and training settings of the first screening's "all five changes".
ALL_CV = {"velocity": True, "mode_queries": True, "cv_anchor": True}
FIXED_TRAINING = {"delta": 1.0, "p_rotate": 0.0}

VARIANTS = (
    Variant("base", "as shipped: the paper's loss, quarter turns, positions only, one head"),
    Variant("rank_ce", "+ cross-entropy on the least-FDE mode", settings={"delta": 1.0}),
    Variant("no_turns", "no quarter-turn augmentation", settings={"p_rotate": 0.0}),
    Variant("velocity", "+ each vector's displacement as features", {"velocity": True}),
    Variant("mode_queries", "per-mode queries in the head", {"mode_queries": True}),
    Variant("cv_anchor", "modes as offsets from constant velocity", {"cv_anchor": True}),
    Variant(
        "all",
        "rank_ce, no_turns, velocity and mode_queries",
        {"velocity": True, "mode_queries": True},
        {"delta": 1.0, "p_rotate": 0.0},
    ),
    Variant("all_cv", "all five changes", ALL_CV, FIXED_TRAINING),
    Variant("focal_state", "+ the focal agent's last step read by the head", {"focal_steps": 1}),
    Variant(
        "focal_track",
        "+ the focal agent's observed steps read by the head",
        {"focal_steps": DEFAULT_TASK.t_obs},
    ),
    Variant(
        "score_endpoints",
        "modes scored from the context and their end points",
        {"score_endpoints": True},
        {"delta": 1.0},
    ),
    Variant("agents_only", "no map polylines (what the map adds)", {"max_map_polylines": 0}),
    Variant(
        "all_cv_scored",
        "all_cv + focal_state + score_endpoints",
        {**ALL_CV, "focal_steps": 1, "score_endpoints": True},
        FIXED_TRAINING,
    ),
    Variant(
        "all_cv_track",
        "all_cv + focal_track + score_endpoints",
        {**ALL_CV, "focal_steps": DEFAULT_TASK.t_obs, "score_endpoints": True},
        FIXED_TRAINING,
    ),
)


def _directions(traj_local: np.ndarray) -> tuple[float, float]:
    """Shares of moving modes (end > 2 m from the origin) whose end points sideways (|angle|
    45-135 degrees) and backwards (> 135), in the focal frame. traj_local (S, K, H, 2)."""
    end = traj_local[:, :, -1].reshape(-1, 2)
    moving = np.hypot(end[:, 0], end[:, 1]) > 2.0
    ang = np.degrees(np.abs(np.arctan2(end[moving, 1], end[moving, 0])))
    if not len(ang):
        return math.nan, math.nan
    return float(np.mean((ang >= 45) & (ang <= 135))), float(np.mean(ang > 135))


def score_variant(model, ev, maps) -> dict:
    """Test metrics of a trained variant."""
    from mpbench.core.contract import focal_truth
    from mpbench.eval.metrics import MetricSettings, mode_top1, score

    pred = model.predict(ev.scenes, maps)
    truth = focal_truth(ev.scenes, ev.task.horizon)
    rules = MetricSettings.for_task(ev.task)
    k6 = score(pred.trajectories, pred.probabilities, truth, 6, rules).summary()
    k1 = score(pred.trajectories, pred.probabilities, truth, 1, rules).summary()
    local = np.stack(
        [s.frame().to_local(t) for s, t in zip(ev.scenes, pred.trajectories, strict=True)]
    )
    side, back = _directions(local)
    return {
        "minFDE6": k6["minFDE"],
        "MR6": k6["MR"],
        "FDE1": k1["FDE"],
        "mode_top1": mode_top1(pred.trajectories, pred.probabilities, truth),
        "sideways": side,
        "backwards": back,
    }


def run_variant(v: Variant, work: Path, base_settings, ev, maps) -> dict:
    from mpbench.models.registry import create_model
    from mpbench.train import train

    settings = replace(base_settings, **{**BASE, **v.settings})
    out = work / f"{v.name}.pt"
    t0 = time.perf_counter()
    info = train("vectornet", "synthetic", "auto", out, settings, progress=False,
                 model_args=v.model_args)  # fmt: skip
    seconds = time.perf_counter() - t0
    model = create_model("vectornet", checkpoint=out)
    return {
        "variant": v.name,
        "what": v.what,
        "model_args": v.model_args,
        "settings": {**BASE, **v.settings},
        "params": sum(p.numel() for p in model.module.parameters()),
        "epochs_run": len(info["history"]),
        "epoch_kept": info["epoch"],
        "stopped": info["stopped"],
        "val_minFDE6": info["val"]["value"],
        "train_seconds": seconds,
        "test": score_variant(model, ev, maps),
    }


def table(rows: list[dict]) -> str:
    from tabulate import tabulate

    head = ["variant", "change", "params", "epochs (kept)", "val minFDE@6", "test minFDE@6",
            "test MR@6", "test FDE@1", "top-1 mode", "sideways", "backwards"]  # fmt: skip
    body = [
        [r["variant"], r["what"], f"{r['params']:,}", f"{r['epochs_run']} ({r['epoch_kept']})",
         f"{r['val_minFDE6']:.2f}", f"{r['test']['minFDE6']:.2f}", f"{r['test']['MR6']:.2f}",
         f"{r['test']['FDE1']:.2f}", f"{r['test']['mode_top1']:.2f}",
         f"{r['test']['sideways']:.0%}", f"{r['test']['backwards']:.0%}"]
        for r in rows
    ]  # fmt: skip
    return tabulate(body, headers=head, tablefmt="github", disable_numparse=True)


def main(argv: list[str] | None = None) -> int:
    from mpbench.core.atomic import atomic_write_json, atomic_write_text
    from mpbench.core.env import environment, provenance
    from mpbench.core.paths import shown_json, shown_text
    from mpbench.data.evalset import load_eval_set
    from mpbench.maps.provider import open_maps
    from mpbench.train import TrainSettings
    from mpbench.train.memory import prepare_training

    prepare_training(restart=argv is None)  # the command line's own process: no tcache
    ap = argparse.ArgumentParser(prog="python -m mpbench.bench.vectornet_ablation")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--work", type=Path, help="keep the checkpoints here")
    ap.add_argument("--variants", default=",".join(v.name for v in VARIANTS))
    ap.add_argument("--max-scenes", type=int, default=1000, help="train scenes (default 1000)")
    ap.add_argument("--epochs", type=int, default=30, help="the cap (default 30)")
    ap.add_argument("--patience", type=int, default=5)
    ap.add_argument("--max-val-scenes", type=int, help="val scenes for selection (default all)")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    known = {v.name: v for v in VARIANTS}
    names = args.variants.split(",")
    bad = [n for n in names if n not in known]
    if bad:
        ap.error(f"--variants: unknown {bad}; known: {', '.join(known)}")
    base = TrainSettings(epochs=args.epochs, patience=args.patience, max_scenes=args.max_scenes,
                         max_val_scenes=args.max_val_scenes, num_threads=args.threads)  # fmt: skip
    ev = load_eval_set("synthetic", "test")
    maps = open_maps("auto")
    args.out.mkdir(parents=True, exist_ok=True)
    command = "python -m mpbench.bench.vectornet_ablation " + " ".join(
        argv if argv is not None else sys.argv[1:]
    )
    done_file = args.out / "ablation.json"

    def recorded() -> list[dict]:  # re-read: several invocations may fill one folder
        return json.loads(done_file.read_text())["rows"] if done_file.exists() else []

    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        for name in names:
            if any(r["variant"] == name for r in recorded()):
                continue
            print(f"{name}: training", flush=True)
            row = run_variant(known[name], work, base, ev, maps)
            row["command"], row["env"] = command, environment(command)
            row["train_settings"] = asdict(base)
            atomic_write_json(done_file, shown_json({"rows": [*recorded(), row]}))
            print(table([row]), flush=True)
    rows = sorted(recorded(), key=lambda r: list(known).index(r["variant"]))
    env = environment(command)
    commands = "\n".join(f"- {r['variant']}: `{r['command']}`" for r in rows)
    text = (
        "VectorNet-style ablation: trained on the first "
        f"{args.max_scenes} synthetic train scenes (AV1 task), epoch selected on val, "
        f"scored on the {len(ev.scenes)} test scenes.\n\n"
        + table(rows)
        + "\n\n"
        + "Each row's command:\n\n"
        + commands
        + "\n\n"
        + provenance(env)
        + "\n"
    )
    atomic_write_text(args.out / "ablation.md", shown_text(text))
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
