#!/usr/bin/env bash
# One MBRL iteration's wall time of the wide preset against the paper preset: two iterations of each (the first
# fits the model from scratch, model_steps_first; the second is a typical later fit, model.steps), no final
# selection, paper then wide back to back (ROUNDS times, default 1) on an otherwise idle machine (under the heavy
# lock). Writes results/broad/iteration-cost.json from the runs' metrics.csv.
set -euo pipefail
cd "$(dirname "$0")/../.."
PYTHON=${PYTHON:-python}
OUT=${OUT:-$(mktemp -d)}
mkdir -p "$OUT"
for round in $(seq 1 "${ROUNDS:-1}"); do
  for preset in paper wide; do
    start=$(date +%s.%N)
    $PYTHON -m modbot.cli train --config "$preset" --set iterations=2 --set select_top=0 --set workers=2 \
      --run-dir "$OUT/$preset-$round" --quiet > "$OUT/$preset-$round.log" 2>&1
    end=$(date +%s.%N)
    echo "$preset $round $(echo "$end - $start" | bc)" >> "$OUT/wall.txt"
  done
done
$PYTHON - "$OUT" <<'PY'
import csv, json, sys
from pathlib import Path
from modbot.train.environment import machine
out = Path(sys.argv[1])
runs = {}
for line in (out / "wall.txt").read_text().splitlines():
    preset, rnd, wall = line.split()
    rows = list(csv.DictReader(open(out / f"{preset}-{rnd}" / "metrics.csv")))
    runs.setdefault(preset, []).append({
        "round": int(rnd), "wall_s": round(float(wall), 1),
        "iterations": [{k: round(float(r[k]), 1) for k in ("seconds_model", "seconds_policy", "seconds_eval",
                                                          "seconds_data", "seconds_total")} for r in rows],
        "designs_drawn": [r.get("designs_drawn", "") for r in rows]})
summary = {}
for preset, rs in runs.items():
    summary[preset] = {f"iteration_{i + 1}_s": round(sum(r["iterations"][i]["seconds_total"] for r in rs) / len(rs), 1)
                       for i in range(2)}
    summary[preset]["wall_s"] = round(sum(r["wall_s"] for r in rs) / len(rs), 1)
ratio = {k: round(summary["wide"][k] / summary["paper"][k], 3) for k in summary["paper"]}
result = {"what": "wall time of one MBRL iteration, wide preset vs paper preset (iterations=2, select_top=0, "
          "workers=2), alternated paper, wide", "machine": machine(), "runs": runs,
          "mean": summary, "wide_over_paper": ratio}
Path("results/broad/iteration-cost.json").write_text(json.dumps(result, indent=1) + "\n")
print(json.dumps({"mean": summary, "wide_over_paper": ratio}, indent=1))
PY
