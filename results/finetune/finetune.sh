#!/usr/bin/env bash
# Fine-tune the shipped policy (checkpoints/modbot-wide.pt) on one design (the `finetune` preset: a search over
# gaits, then imitation of the best), then measure the result, the shipped policy (zero-shot), the tripod baseline
# and the gait the search chose on the terrain at 2 and 10 cm: 10 episodes x 200 steps, seed 0, each episode on its
# own evaluation draw of the terrain (none that the fine-tune trained or searched on); the fine-tuned policy blindfolded
# too (the same episodes with a flat heightmap: how much of what it learnt reads the terrain).
#   bash results/finetune/finetune.sh DESIGN [TERRAIN] [--set FIELD=VALUE ...]
# FROM=CHECKPOINT starts from another policy file (it is then the zero-shot controller too) and NAME=TAG writes
# results/finetune/pilots/DESIGN-TERRAIN-TAG-* instead: a pilot, not the preset's result. SEED=N fine-tunes with
# `--seed N` and writes results/finetune/seeds/DESIGN-TERRAIN-sN-{finetuned.json,metrics.csv,time.txt} (the
# references do not depend on the fine-tune's seed: they are seed 0's files).
# Run from the repository root, alone on the machine (it uses both cores). Writes
# results/finetune/DESIGN-TERRAIN-{finetuned,finetuned-blind,zero-shot,tripod,demonstrator}.json, -metrics.csv and
# -time.txt.
set -euo pipefail
design=$1; shift
terrain=stairs
if [ $# -gt 0 ] && [ "${1#--}" = "$1" ]; then terrain=$1; shift; fi
from=${FROM:-checkpoints/modbot-wide.pt}
out=results/finetune; stem=$design-$terrain; seed=()
if [ -n "${NAME:-}" ]; then out=results/finetune/pilots; stem=$design-$terrain-$NAME; fi
if [ -n "${SEED:-}" ]; then out=results/finetune/seeds; stem=$design-$terrain-s$SEED; seed=(--seed "$SEED"); fi
mkdir -p "$out"
run=runs/finetune-$stem
py=${PYTHON:-python}
rm -rf "$run"
start=$(date +%s)
$py -m modbot.cli train --config finetune --design "$design" --terrain "$terrain" --set workers=2 \
  --set init_checkpoint="$from" "${seed[@]}" "$@" \
  --run-dir "$run" --quiet
echo "fine-tune wall time: $(( $(date +%s) - start )) s" | tee "$out/$stem-time.txt"
cp "$run/metrics.csv" "$out/$stem-metrics.csv"
evaluate() {  # NAME CONTROLLER [EVAL OPTION ...]
  $py -m modbot.cli eval --controller "$2" --design "$design" --terrain "$terrain" --height-cm 2 \
    --height-cm 10 --episodes 10 --steps 200 --seed 0 --terrain-draw episode --workers 2 --quiet \
    --out "$out/$stem-$1.json" "${@:3}"
}
evaluate finetuned "$run/policy-best.pt"
[ -n "${SEED:-}" ] && exit 0
evaluate finetuned-blind "$run/policy-best.pt" --blind
evaluate zero-shot "$from"
evaluate tripod tripod
# The gait the search chose, which the fine-tuned policy file records.
gait=$($py -c "import sys, torch; print(torch.load(sys.argv[1], weights_only=True)['demonstrator'])" \
  "$run/policy-best.pt")
evaluate demonstrator "$gait"
