"""Every Table 1 kept under results/ on one line each: the mean of its eight rows, the rows ahead of the tripod,
and the rows themselves (the order of `modbot compare`), as a markdown table for docs/results.md; the tripod's
line is the baseline of the shipped policy's table.

    python results/table1_summary.py
"""

import json
from pathlib import Path


def row_key(row: dict) -> str:
    return f"{row['designs']} designs, {row['terrains']} terrains, {row['height_cm']:g} cm"


def main() -> None:
    here = Path(__file__).parent
    tables = {path: json.loads(path.read_text())["table"] for path in sorted(here.rglob("table1*.json"))}
    keys = [row_key(r) for r in next(iter(tables.values()))]
    print("| file | mean (m) | rows ahead | " + " | ".join(keys) + " |")
    print("|---" * (len(keys) + 3) + "|")
    tripod = tables[here / "table1.json"]
    print(f"| tripod (`table1.json`) | {sum(r['baseline'] for r in tripod) / len(tripod):.2f} | – | "
          + " | ".join(f"{r['baseline']:.2f}" for r in tripod) + " |")
    for path, rows in tables.items():
        if [row_key(r) for r in rows] != keys:
            raise SystemExit(f"{path}: its rows are not in the order {keys}")
        mean = sum(r["controller"] for r in rows) / len(rows)
        ahead = sum(r["controller"] > r["baseline"] for r in rows)
        cells = " | ".join(f"{r['controller']:.2f}" for r in rows)
        print(f"| `{path.relative_to(here)}` | {mean:.2f} | {ahead} / {len(rows)} | {cells} |")


if __name__ == "__main__":
    main()
