#!/usr/bin/env bash
# The shipped paper checkpoint against the tripod on evaluation draws (each episode its own stair or curb
# instance, never trained on): breadth and features passed over fourleg-unseen, and risers passed on the training
# designs, 10 cm, 5 episodes per cell. Writes results/broad/shipped-*.json.
set -euo pipefail
cd "$(dirname "$0")/../.."
PYTHON=${PYTHON:-python}
$PYTHON -m modbot.cli eval --controller results/old-simulator/modbot-paper.pt --design fourleg-unseen --terrain stairs \
  --terrain curbs --height-cm 10 --episodes 5 --terrain-draw episode --breadth --workers 2 --quiet \
  --out results/broad/shipped-fourleg-unseen-10cm.json
$PYTHON -m modbot.cli eval --controller results/old-simulator/modbot-paper.pt --design train --terrain stairs \
  --terrain curbs --height-cm 10 --episodes 5 --terrain-draw episode --breadth --workers 2 --quiet \
  --out results/broad/shipped-train-10cm.json
