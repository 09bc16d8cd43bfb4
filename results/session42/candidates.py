"""Does the final selection's score foretell the held-out designs? For every selection candidate of a run whose
Table 1 was measured (`table1.json` for the winner, `table1-iterNNN.json` for the others), its selection score on the
training designs and its mean on the validation designs (group `val`, `val-iterNNN.json` from `modbot eval --design
val`) beside its Table 1 means over the training and the held-out designs, as a markdown table.

    python results/session42/candidates.py results/session42/s42-preset-s3
"""

import argparse
import json
from pathlib import Path


def group_mean(rows: list[dict], designs: str) -> float:
    picked = [r["controller"] for r in rows if r["designs"] == designs]
    return sum(picked) / len(picked)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="a run's kept files: selection.json and its Table 1 files")
    run = parser.parse_args().run
    selection = json.loads((run / "selection.json").read_text())
    print("| iteration | selection score (m) | at 2 / 10 cm (m) | `val` designs, 2 cm (m) | "
          "Table 1, training designs (m) | Table 1, held-out designs (m) |")
    print("|---|---|---|---|---|---|")
    for candidate in sorted(selection["candidates"], key=lambda c: -c["distance"]):
        iteration = candidate["iteration"]
        name = "table1.json" if iteration == selection["winner"] else f"table1-iter{iteration:03d}.json"
        if not (run / name).exists():
            continue
        rows = json.loads((run / name).read_text())["table"]
        heights = " / ".join(f"{v:.2f}" for v in candidate["per_height"].values())
        val_file = run / f"val-iter{iteration:03d}.json"
        val = "–"
        if val_file.exists():
            cells = json.loads(val_file.read_text())
            val = f"{sum(c['mean'] for c in cells) / len(cells):.2f}"
        print(f"| {iteration} | {candidate['distance']:.2f} | {heights} | {val} | {group_mean(rows, 'seen'):.2f} | "
              f"{group_mean(rows, 'unseen'):.2f} |")


if __name__ == "__main__":
    main()
