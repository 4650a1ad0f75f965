"""Why the Set Transformer's most probable mode is no better than chance: an ablation (issue 33).

Each variant is one `mpbench train` command on the real Argoverse 1 sample's train part (the
recipe of results/av1_sample/TRAINING.md, plus the variant's options), one training per model and
seed, its epoch kept on val. A row reports the kept epoch's **val** figures (the test part is
never loaded here): the mode ranking's top-1 accuracy, K = 1 FDE, minFDE@6, with the epochs run
(kept) and the minutes the epochs took, as mean ± std over the seeds:

    python -m mpbench.bench.st_ranking_ablation --out results/st_ranking_ablation \\
        --work /work/ckpt/st_ablation --variants base,scorer_mlp --seeds 0,1,2

A training that has ended in --work already is read, not run again, and a killed one goes on
from its last epoch (several invocations may fill one folder; `--collect` trains nothing and
makes the table of what --work holds);
`ablation.json` holds every training's command, figures and environment, `ablation.md` the
table. Never commit --work: the weights are trained on Argoverse data.
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: The data, map and recipe of results/av1_sample/TRAINING.md, every row's common part.
DATA = "av1:../shared/data/argoverse1/av1-sample.tar.xz"
MAP = "osm:../shared/data/osm/argoverse-navmap"
RECIPE = ("--epochs", "100", "--batch", "64", "--lr", "1e-3", "--threads", "1")


@dataclass(frozen=True)
class Variant:
    name: str
    what: str
    options: tuple[str, ...] = ()  #: `mpbench train` options over the recipe
    #: a second stage: the variant whose checkpoint (same model and seed) it starts from
    #: (`--init`); its row's epochs and minutes are its own stage's
    init: str | None = None


#: A ranking stage (`mpbench train --init`): the wider trajectory score head fitted alone on a
#: trained model, on the ranking cross-entropy alone, its epoch selected on val brier-minFDE@6
#: (minFDE@6 cannot move when the trajectories are frozen).
RANK_STAGE = (
    "--model-arg", "scorer=focal_query_trajectory", "--train-only", "score_head",
    "--alpha", "0", "--beta", "0", "--gamma", "0", "--select-metric", "brier-minFDE",
)  # fmt: skip


def _arg(key: str, value: str) -> tuple[str, str]:
    return ("--model-arg", f"{key}={value}")


#: The Set Transformer's options as they were before this ablation (its first recipe), given in
#: every command so that a row means the same whatever the defaults (a later `--model-arg` of
#: the same key, a variant's, wins).
BASE = (*_arg("scorer", "linear"), *_arg("detach_scores", "false"), *_arg("quarter_turns", "true"))

VARIANTS = (
    Variant("base", "as trained today: Linear score head on each mode's query, CE weight 1"),
    Variant("no_ce", "the paper's loss: no ranking cross-entropy (delta 0)", ("--delta", "0")),
    Variant("ce_x5", "ranking cross-entropy weight 5", ("--delta", "5")),
    Variant("no_nll", "no mixture NLL (alpha 0): the CE alone ranks", ("--alpha", "0")),
    Variant("detached", "the Linear score head on detached queries", _arg("detach_scores", "true")),
    Variant(
        "brier_select",
        "epoch, plateaus, patience on val brier-minFDE@6",
        ("--select-metric", "brier-minFDE"),
    ),
    Variant(
        "no_turns", "no quarter-turn augmentation (VectorNet trains without)", ("--p-rotate", "0")
    ),
    Variant("scorer_mlp", "an MLP score head on each mode's query", _arg("scorer", "mlp")),
    Variant(
        "scorer_endpoint",
        "an MLP on the mode's query and its end point",
        _arg("scorer", "endpoint"),
    ),
    Variant(
        "scorer_focal_endpoint",
        "an MLP on the focal token and the mode's end point",
        _arg("scorer", "focal_endpoint"),
    ),
    Variant(
        "focal_no_turns",
        "scorer_focal_endpoint without quarter turns",
        (*_arg("scorer", "focal_endpoint"), "--p-rotate", "0"),
    ),
    Variant(
        "focal_ce_x2",
        "scorer_focal_endpoint, ranking cross-entropy weight 2",
        (*_arg("scorer", "focal_endpoint"), "--delta", "2"),
    ),
    Variant(
        "focal_query_endpoint",
        "an MLP on the focal token, the mode's query and its end point",
        _arg("scorer", "focal_query_endpoint"),
    ),
    Variant(
        "focal_goal_endpoint",
        "scorer_focal_endpoint plus the offset to the nearest goal point (goal models)",
        _arg("scorer", "focal_goal_endpoint"),
    ),
    Variant(
        "focal_detached",
        "scorer_focal_endpoint on the detached focal token",
        (*_arg("scorer", "focal_endpoint"), *_arg("detach_scores", "true")),
    ),
    Variant(
        "focal_brier",
        "scorer_focal_endpoint, selected on brier-minFDE@6",
        (*_arg("scorer", "focal_endpoint"), "--select-metric", "brier-minFDE"),
    ),
    Variant(
        "focal_mirror",
        "scorer_focal_endpoint, mirror images (p 0.5) in place of quarter turns",
        (*_arg("scorer", "focal_endpoint"), "--p-rotate", "0", "--p-mirror", "0.5"),
    ),
    Variant(
        "focal_turns_mirror",
        "scorer_focal_endpoint, mirror images (p 0.5) as well as quarter turns",
        (*_arg("scorer", "focal_endpoint"), "--p-mirror", "0.5"),
    ),
    Variant(
        "mirror_rank_stage",
        "focal_mirror, then a ranking stage: a focal_query_trajectory head fitted alone",
        RANK_STAGE,
        init="focal_mirror",
    ),
    Variant(
        "focal_rank_stage",
        "scorer_focal_endpoint, then a ranking stage: a focal_query_trajectory head fitted alone",
        RANK_STAGE,
        init="scorer_focal_endpoint",
    ),
    Variant(
        "mlp_no_turns",
        "scorer_mlp without quarter turns",
        (*_arg("scorer", "mlp"), "--p-rotate", "0"),
    ),
    Variant(
        "endpoint_no_turns",
        "scorer_endpoint without quarter turns",
        (*_arg("scorer", "endpoint"), "--p-rotate", "0"),
    ),
    Variant(
        "mlp_no_turns_ce_x5",
        "mlp_no_turns, ranking cross-entropy weight 5",
        (*_arg("scorer", "mlp"), "--p-rotate", "0", "--delta", "5"),
    ),
    Variant(
        "mlp_brier",
        "scorer_mlp, selected on brier-minFDE@6",
        (*_arg("scorer", "mlp"), "--select-metric", "brier-minFDE"),
    ),
    Variant(
        "mlp_ce_x5",
        "scorer_mlp, ranking cross-entropy weight 5",
        (*_arg("scorer", "mlp"), "--delta", "5"),
    ),
    Variant(
        "endpoint_detached",
        "scorer_endpoint on detached queries",
        (*_arg("scorer", "endpoint"), *_arg("detach_scores", "true")),
    ),
    Variant(
        "endpoint_brier",
        "scorer_endpoint, selected on brier-minFDE@6",
        (*_arg("scorer", "endpoint"), "--select-metric", "brier-minFDE"),
    ),
    Variant(
        "endpoint_ce_x2",
        "scorer_endpoint, ranking cross-entropy weight 2",
        (*_arg("scorer", "endpoint"), "--delta", "2"),
    ),
    Variant(
        "endpoint_ce_x5",
        "scorer_endpoint, ranking cross-entropy weight 5",
        (*_arg("scorer", "endpoint"), "--delta", "5"),
    ),
    Variant(
        "endpoint_brier_ce_x2",
        "endpoint_brier, ranking cross-entropy weight 2",
        (*_arg("scorer", "endpoint"), "--select-metric", "brier-minFDE", "--delta", "2"),
    ),
    Variant(
        "endpoint_no_nll",
        "scorer_endpoint, no mixture NLL (alpha 0): the CE alone ranks",
        (*_arg("scorer", "endpoint"), "--alpha", "0"),
    ),
    Variant(
        "endpoint_soft",
        "scorer_endpoint, the CE's target softmax(-FDE / 2 m) over the modes",
        (*_arg("scorer", "endpoint"), "--rank-temperature", "2"),
    ),
    Variant(
        "endpoint_brier_ce_x5",
        "endpoint_brier, ranking cross-entropy weight 5",
        (*_arg("scorer", "endpoint"), "--select-metric", "brier-minFDE", "--delta", "5"),
    ),
)

_VARIANTS = {v.name: v for v in VARIANTS}


def checkpoint(work: Path, model: str, variant: str, seed: int) -> Path:
    """Where one training's checkpoint lives under --work."""
    return work / model / variant / f"seed{seed}.pt"


def command(model: str, v: Variant, seed: int, work: Path) -> list[str]:
    """The `mpbench train` command of one training: the base recipe's model options spelled
    out (`BASE`, the defaults the rows were trained against), then the variant's (a second
    stage's after those of the stage it starts from, so that it builds the same model)."""
    out = checkpoint(work, model, v.name, seed)
    start = () if v.init is None else ("--init", str(checkpoint(work, model, v.init, seed)))
    before = () if v.init is None else _VARIANTS[v.init].options
    return ["mpbench", "train", model, "--data", DATA, "--map", MAP, "--out", str(out),
            *RECIPE, "--seed", str(seed), *BASE, *before, *v.options, *start]  # fmt: skip


def figures(sidecar: Path) -> dict:
    """The kept epoch's val figures and the training's length from a checkpoint's sidecar."""
    info = json.loads(sidecar.read_text())
    val = info["val"]
    return {
        "top1": val["mode_top1"],
        "fde1": val["k1"]["FDE"],
        "minfde6": val["k6"]["minFDE"],
        "epochs": len(info["history"]),
        "kept": info["epoch"],
        "minutes": sum(r["train_seconds"] + r["val_seconds"] for r in info["history"]) / 60,
        "stopped": info["stopped"],
    }


def _finished(sidecar: Path) -> bool:
    """Whether the training of this sidecar has ended (a running one's has no "stopped" yet)."""
    return sidecar.exists() and "stopped" in json.loads(sidecar.read_text())


def _mean_std(values: list[float], digits: int) -> str:
    if len(values) == 1:
        return f"{values[0]:.{digits}f}"
    return f"{np.mean(values):.{digits}f} ± {np.std(values, ddof=1):.{digits}f}"


def table(rows: list[dict], variants: dict[str, Variant]) -> str:
    """One line per (model, variant): the figures' mean ± sample std over its seeds."""
    from tabulate import tabulate

    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["model"], r["variant"]), []).append(r)
    order = list(variants)
    body = []
    for (model, name), rs in sorted(groups.items(), key=lambda g: (g[0][0], order.index(g[0][1]))):
        f = [r["figures"] for r in sorted(rs, key=lambda r: r["seed"])]
        body.append([
            model, name, variants[name].what, ",".join(str(r["seed"]) for r in rs),
            _mean_std([x["top1"] for x in f], 2), _mean_std([x["fde1"] for x in f], 2),
            _mean_std([x["minfde6"] for x in f], 2),
            ", ".join(f"{x['epochs']} ({x['kept']})" for x in f),
            _mean_std([x["minutes"] for x in f], 1),
        ])  # fmt: skip
    head = ["model", "variant", "change", "seeds", "val top-1", "val K=1 FDE", "val minFDE@6",
            "epochs (kept)", "minutes"]  # fmt: skip
    return tabulate(body, headers=head, tablefmt="github", disable_numparse=True)


def run_one(model: str, v: Variant, seed: int, work: Path) -> dict:
    """Train one (model, variant, seed) unless its training has ended; its row. A killed one
    goes on from its last epoch (`--resume`, which ends with the weights an uninterrupted run
    writes, so the command shown leaves it out)."""
    from mpbench.core.env import environment
    from mpbench.core.paths import shown_text

    if v.init is not None:  # its first stage, trained (or read) first
        run_one(model, _VARIANTS[v.init], seed, work)
    out = checkpoint(work, model, v.name, seed)
    argv = command(model, v, seed, work)
    sidecar = out.with_suffix(".json")
    if not _finished(sidecar):
        out.parent.mkdir(parents=True, exist_ok=True)
        print(f"{model} {v.name} seed {seed}: training", flush=True)
        subprocess.run([sys.executable, "-m", "mpbench", *argv[1:], "--resume"], check=True)
    shown = shown_text(shlex.join(argv))  # --out under --work: $WORK/MODEL/VARIANT/seedS.pt
    return {"model": model, "variant": v.name, "seed": seed, "command": shown,
            "figures": figures(sidecar), "env": environment(shown)}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    from mpbench.core.atomic import atomic_write_json, atomic_write_text
    from mpbench.core.env import environment, provenance
    from mpbench.core.paths import shown_json, shown_text

    known = _VARIANTS
    ap = argparse.ArgumentParser(prog="python -m mpbench.bench.st_ranking_ablation")
    ap.add_argument("--out", type=Path, required=True, help="ablation.md and ablation.json")
    ap.add_argument("--work", type=Path, required=True, help="checkpoints (outside the repo)")
    ap.add_argument("--variants", default=",".join(known))
    ap.add_argument("--models", default="set_transformer")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument(
        "--collect", action="store_true", help="train nothing: rows of the trainings --work holds"
    )
    args = ap.parse_args(argv)
    names = args.variants.split(",")
    bad = [n for n in names if n not in known]
    if bad:
        ap.error(f"--variants: unknown {bad}; known: {', '.join(known)}")
    seeds = [int(s) for s in args.seeds.split(",")]
    args.out.mkdir(parents=True, exist_ok=True)
    done_file = args.out / "ablation.json"

    def recorded() -> list[dict]:  # re-read: several invocations may fill one folder
        return json.loads(done_file.read_text())["rows"] if done_file.exists() else []

    for model in args.models.split(","):
        for name in names:
            for seed in seeds:
                key = (model, name, seed)
                if any((r["model"], r["variant"], r["seed"]) == key for r in recorded()):
                    continue
                sidecar = checkpoint(args.work, model, name, seed).with_suffix(".json")
                if args.collect and not _finished(sidecar):
                    continue
                row = run_one(model, known[name], seed, args.work)
                kept = [r for r in recorded() if (r["model"], r["variant"], r["seed"]) != key]
                atomic_write_json(done_file, shown_json({"rows": [*kept, row]}))
    rows = recorded()
    text = (
        "Set Transformer ranking ablation: each row one `mpbench train` recipe on the AV1 "
        "sample's train part, its kept epoch's figures on the val part (mean ± std over the "
        "seeds).\n\n" + table(rows, known) + "\n\nEach training's command:\n\n"
        + "\n".join(f"- `{r['command']}`" for r in rows)
        + "\n\n" + provenance(environment()) + "\n"
    )  # fmt: skip
    atomic_write_text(args.out / "ablation.md", shown_text(text))
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
