#!/usr/bin/env bash
# Trains the weights shipped in mpbench/models/checkpoints/<task>/ (<name>.pt and its
# <name>.json), so that `mpbench run --all [--task av2]` needs no training: every torch model in
# the registry, for one task, on the synthetic default (train 4,000 scenes of the task's length,
# validated on its 500 val scenes; never Argoverse data), with the paper's recipe (`mpbench train
# --help`), seed 0. The epoch and the learning-rate plateaus are chosen on val; test is never
# read.
#
#   scripts/train_default_checkpoints.sh                 # all of them for av1, one process each
#   TASK=av2 scripts/train_default_checkpoints.sh        # for Argoverse 2's task (50 -> 60 steps)
#   TASK=av2-multi scripts/train_default_checkpoints.sh  # its multi-agent task's joint models
#   EPOCHS=5 scripts/train_default_checkpoints.sh set_transformer vectornet
#   PROCS=2 scripts/train_default_checkpoints.sh         # data-parallel: torchrun, 2 processes
#   SEEDS="0 1 2" OUT=runs/seeds/av1 scripts/train_default_checkpoints.sh   # OUT/<name>/seed<S>.pt
#   SEEDS=2 OUT=runs/seeds/av1 scripts/train_default_checkpoints.sh lstm_mhsa  # one more seed
#   MODEL_ARGS="scorer=endpoint" scripts/train_default_checkpoints.sh set_transformer  # shipped
#   DATA=av1:../shared/data/argoverse1/av1-sample.tar.xz MAP=osm:../shared/data/osm/argoverse-navmap \
#     SEEDS="0 1 2" OUT=runs/seeds/av1-sample scripts/train_default_checkpoints.sh
#
# SEEDS, when set (even to one seed), write one folder per model, OUT/<name>/seed<S>.pt, which
# `mpbench run --checkpoints OUT` scores as one row (the mean and std over the seeds); unset,
# seed 0 is written as OUT/<name>.pt, the shipped layout. DATA other than synthetic needs an OUT outside the
# package: weights trained on Argoverse data are never shipped (CC BY-NC-SA 4.0).
#
# Environment: TASK (av1 or av2, default av1), EPOCHS (default 100, a cap: training stops 8
# epochs after its best on val), THREADS (torch threads per process, default: cores / PROCS),
# PROCS (default 1), MPBENCH (default: the mpbench of this checkout's .venv, else on PATH),
# PYTHON (default: the python beside MPBENCH), OUT (default mpbench/models/checkpoints/$TASK),
# SEEDS (default: seed 0, as OUT/<name>.pt), DATA (default synthetic), MAP (default auto),
# MODEL_ARGS (model options over the registry's defaults, KEY=VALUE separated by spaces, each
# given as --model-arg), RESUME (1: pass --resume, so that a killed run of the script goes on
# where each training stopped and keeps the trainings that finished; default: train every
# model afresh).
# Results depend on the thread and process counts only through float rounding; each checkpoint
# records its settings, world size and data hash, and its .json sidecar the per-epoch history.
set -euo pipefail

cd "$(dirname "$0")/.."
TASK="${TASK:-av1}"
case "$TASK" in  # a joint task ships its joint models (their weights beside av2's, same shape)
  av1|av2) MODELS=(lstm_mhsa lstm_mhsa_goals set_transformer set_transformer_goals
                   set_transformer_paper vectornet)
           SHIPPED="mpbench/models/checkpoints/$TASK" ;;
  av2-multi) MODELS=(vectornet_joint); SHIPPED="mpbench/models/checkpoints/av2" ;;
  *) echo "train_default_checkpoints.sh: TASK must be av1, av2 or av2-multi, not '$TASK'" >&2
     exit 2 ;;
esac
EPOCHS="${EPOCHS:-100}"
PROCS="${PROCS:-1}"
THREADS="${THREADS:-$(( $(nproc) / PROCS > 0 ? $(nproc) / PROCS : 1 ))}"
if [[ -n "${MPBENCH:-}" ]]; then :; elif [[ -x .venv/bin/mpbench ]]; then MPBENCH=.venv/bin/mpbench
else MPBENCH=mpbench; fi
PYTHON="${PYTHON:-$(dirname "$(command -v "$MPBENCH")")/python}"
OUT="${OUT:-$SHIPPED}"
DATA="${DATA:-synthetic}"
MAP="${MAP:-auto}"
read -r -a SEED_LIST <<< "${SEEDS:-0}"
read -r -a MODEL_ARG_LIST <<< "${MODEL_ARGS:-}"
if [[ "$DATA" != synthetic* && "$(realpath -m "$OUT")" == "$(realpath -m mpbench/models/checkpoints)"* ]]; then
  echo "train_default_checkpoints.sh: DATA=$DATA is not synthetic: give an OUT outside $SHIPPED" >&2
  exit 2
fi

# Every torch model of the registry for the task's kind (joint or single-agent) must be listed
# above (a new one would ship untrained), but the architectures for cost only (family reference:
# random weights by design) and plug-ins' models (family user: not shipped here).
"$PYTHON" - "$TASK" "${MODELS[@]}" <<'EOF'
import sys

from mpbench.core.errors import MpbenchError
from mpbench.core.task import parse_task
from mpbench.models.registry import cost_only, create_model, list_models, model_info

task = parse_task(sys.argv[1])


def is_torch(name: str) -> bool:
    try:  # torch models take pretrained=; the others do not
        return hasattr(create_model(name, task=task, pretrained=False), "module")
    except MpbenchError:
        return False


listed = set(sys.argv[2:])
shipped = [n for n in list_models() if model_info(n).family != "user"  # not plug-ins' models
           and model_info(n).joint == task.joint]
missing = sorted(n for n in shipped if n not in listed and not cost_only(n) and is_torch(n))
if missing:
    sys.exit(f"train_default_checkpoints.sh: add {', '.join(missing)} to MODELS")
EOF

if [[ $# -gt 0 ]]; then MODELS=("$@"); fi
mkdir -p "$OUT"
for m in "${MODELS[@]}"; do
  for seed in "${SEED_LIST[@]}"; do
    dest="$OUT/$m.pt"
    if [[ -n "${SEEDS:-}" ]]; then mkdir -p "$OUT/$m"; dest="$OUT/$m/seed$seed.pt"; fi
    args=("$m" --data "$DATA" --task "$TASK" --map "$MAP" --out "$dest" --epochs "$EPOCHS"
          --batch 64 --lr 1e-3 --seed "$seed" --threads "$THREADS")
    for a in "${MODEL_ARG_LIST[@]}"; do args+=(--model-arg "$a"); done
    if [[ "${RESUME:-0}" == 1 ]]; then args+=(--resume); fi
    echo "+ $m: ${args[*]}" >&2
    if [[ "$PROCS" -gt 1 ]]; then
      OMP_NUM_THREADS="$THREADS" "$PYTHON" -m torch.distributed.run --standalone \
        --nproc_per_node="$PROCS" -m mpbench train "${args[@]}"
    else
      "$MPBENCH" train "${args[@]}"
    fi
  done
done
