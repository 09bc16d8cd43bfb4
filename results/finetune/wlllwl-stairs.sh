#!/usr/bin/env bash
# Fine-tune the shipped policy on the test design wlllwl on stairs (the `finetune` preset), then measure the
# result, the shipped policy (zero-shot) and the tripod baseline on stairs at 2 and 10 cm: 10 episodes x 200
# steps, seed 0. Run from the repository root, alone on the machine (it uses both cores):
#   flock /tmp/modbot-heavy.lock bash results/finetune/wlllwl-stairs.sh
set -euo pipefail
out=results/finetune
run=runs/finetune-wlllwl-stairs
py=${PYTHON:-python}
rm -rf "$run"
start=$(date +%s)
$py -m modbot.cli train --config finetune --design wlllwl --terrain stairs --set workers=2 --run-dir "$run" --quiet
echo "fine-tune wall time: $(( $(date +%s) - start )) s" | tee "$out/wlllwl-stairs-time.txt"
cp "$run/metrics.csv" "$out/wlllwl-stairs-metrics.csv"
for which in finetuned:$run/policy-best.pt zero-shot:checkpoints/modbot-paper.pt tripod:tripod; do
  name=${which%%:*}; controller=${which#*:}
  $py -m modbot.cli eval --controller "$controller" --design wlllwl --terrain stairs --height-cm 2 --height-cm 10 \
    --episodes 10 --steps 200 --seed 0 --workers 2 --quiet --out "$out/wlllwl-stairs-$name.json"
done
