#!/usr/bin/env bash
# Fine-tune the shipped policy (checkpoints/modbot-wide.pt) on one design (the `finetune` preset), then measure the
# result, the shipped policy (zero-shot) and the tripod baseline on the terrain at 2 and 10 cm: 10 episodes x 200
# steps, seed 0, each episode on its own evaluation draw of the terrain (none that the fine-tune trained on).
#   bash results/finetune/finetune.sh DESIGN [TERRAIN] [--set FIELD=VALUE ...]
# FROM=CHECKPOINT starts from another policy file (it is then the zero-shot controller too) and NAME=TAG writes
# results/finetune/pilots/DESIGN-TERRAIN-TAG-* instead: a pilot, not the preset's result.
# Run from the repository root, alone on the machine (it uses both cores). Writes
# results/finetune/DESIGN-TERRAIN-{finetuned,zero-shot,tripod}.json, -metrics.csv and -time.txt.
set -euo pipefail
design=$1; shift
terrain=stairs
if [ $# -gt 0 ] && [ "${1#--}" = "$1" ]; then terrain=$1; shift; fi
from=${FROM:-checkpoints/modbot-wide.pt}
out=results/finetune; stem=$design-$terrain
if [ -n "${NAME:-}" ]; then out=results/finetune/pilots; stem=$design-$terrain-$NAME; fi
run=runs/finetune-$stem
py=${PYTHON:-python}
rm -rf "$run"
start=$(date +%s)
$py -m modbot.cli train --config finetune --design "$design" --terrain "$terrain" --set workers=2 \
  --set init_checkpoint="$from" "$@" \
  --run-dir "$run" --quiet
echo "fine-tune wall time: $(( $(date +%s) - start )) s" | tee "$out/$stem-time.txt"
cp "$run/metrics.csv" "$out/$stem-metrics.csv"
for which in finetuned:$run/policy-best.pt zero-shot:$from tripod:tripod; do
  name=${which%%:*}; controller=${which#*:}
  $py -m modbot.cli eval --controller "$controller" --design "$design" --terrain "$terrain" --height-cm 2 \
    --height-cm 10 --episodes 10 --steps 200 --seed 0 --terrain-draw episode --workers 2 --quiet \
    --out "$out/$stem-$name.json"
done
