#!/usr/bin/env bash
# Fine-tune the shipped policy (checkpoints/modbot-wide.pt) on one design (the `finetune` preset), then measure the
# result, the shipped policy (zero-shot) and the tripod baseline on the terrain at 2 and 10 cm: 10 episodes x 200
# steps, seed 0, each episode on its own evaluation draw of the terrain (none that the fine-tune trained on).
#   bash results/finetune/finetune.sh DESIGN [TERRAIN] [--set FIELD=VALUE ...]
# Run from the repository root, alone on the machine (it uses both cores). Writes
# results/finetune/DESIGN-TERRAIN-{finetuned,zero-shot,tripod}.json, -metrics.csv and -time.txt.
set -euo pipefail
design=$1; shift
terrain=stairs
if [ $# -gt 0 ] && [ "${1#--}" = "$1" ]; then terrain=$1; shift; fi
out=results/finetune
run=runs/finetune-$design-$terrain
py=${PYTHON:-python}
rm -rf "$run"
start=$(date +%s)
$py -m modbot.cli train --config finetune --design "$design" --terrain "$terrain" --set workers=2 "$@" \
  --run-dir "$run" --quiet
echo "fine-tune wall time: $(( $(date +%s) - start )) s" | tee "$out/$design-$terrain-time.txt"
cp "$run/metrics.csv" "$out/$design-$terrain-metrics.csv"
for which in finetuned:$run/policy-best.pt zero-shot:checkpoints/modbot-wide.pt tripod:tripod; do
  name=${which%%:*}; controller=${which#*:}
  $py -m modbot.cli eval --controller "$controller" --design "$design" --terrain "$terrain" --height-cm 2 \
    --height-cm 10 --episodes 10 --steps 200 --seed 0 --terrain-draw episode --workers 2 --quiet \
    --out "$out/$design-$terrain-$name.json"
done
