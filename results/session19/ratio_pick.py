"""Would picking the iteration by its ratio to the tripod change the pick? Re-scores every run's selection candidates.

The final selection scores each candidate by its mean distance over the training designs at 2 and 10 cm. Scoring
by the ratio to the tripod instead (the Table 1 target is a ratio) weighs 10 cm about twice as much, since the
tripod goes half as far there. The tripod's figures are its seen-designs, seen-terrains cells of Table 1.

    python results/session19/ratio_pick.py [RUN_DIR ...] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def tripod_per_height(table1: Path) -> dict[str, float]:
    """-> {height_cm as in selection.json: the tripod's mean distance on the training designs and terrains}."""
    rows = json.loads(table1.read_text())["table"]
    seen = [r for r in rows if r["designs"] == "seen" and r["terrains"] == "seen"]
    return {f"{float(r['height_cm'])}": r["baseline"] for r in seen}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="*", type=Path, help="run directories (default: every runs/*/ with a selection)")
    p.add_argument("--baseline", type=Path, default=ROOT / "results/paper-session8/table1.json")
    p.add_argument("--out", type=Path, default=Path(__file__).with_name("ratio_pick.json"))
    args = p.parse_args()
    tripod = tripod_per_height(args.baseline)
    runs = args.runs or sorted(d for d in (ROOT / "runs").iterdir() if (d / "selection.json").exists())
    out = []
    for run in runs:
        cands = json.loads((run / "selection.json").read_text())["candidates"]
        by_distance = max(cands, key=lambda c: c["distance"])
        by_ratio = max(cands, key=lambda c: sum(c["per_height"][h] / tripod[h] for h in tripod))
        row = {"run": run.name, "candidates": len(cands),
               "distance_pick": by_distance["iteration"], "distance_pick_per_height": by_distance["per_height"],
               "ratio_pick": by_ratio["iteration"], "ratio_pick_per_height": by_ratio["per_height"]}
        out.append(row)
        print(f"{run.name:22s} by distance: it. {row['distance_pick']:2d}  by ratio: it. {row['ratio_pick']:2d}"
              + ("" if row["distance_pick"] == row["ratio_pick"] else "  <- differs"))
    changed = sum(r["distance_pick"] != r["ratio_pick"] for r in out)
    print(f"{changed} of {len(out)} runs would pick another iteration (tripod per height: {tripod})")
    args.out.write_text(json.dumps({"tripod_per_height": tripod, "runs": out}, indent=1))


if __name__ == "__main__":
    main()
