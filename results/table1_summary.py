"""Every Table 1 kept under results/ on one line each: the mean of its eight rows, of the four rows of the training
designs and of the four of the held-out designs, the rows ahead of the tripod, and the rows themselves (the order
of `modbot compare`), as a markdown table for docs/results.md; the tripod's line is the baseline of the shipped
policy's table.

    python results/table1_summary.py
"""

import json
from pathlib import Path


def row_key(row: dict) -> str:
    return f"{row['designs']} designs, {row['terrains']} terrains, {row['height_cm']:g} cm"


def read_tables(paths: list[Path]) -> tuple[dict[Path, list[dict]], list[str]]:
    """The Table 1 rows of each file and the row keys they share; exits naming a file whose rows are out of order."""
    tables = {path: json.loads(path.read_text())["table"] for path in paths}
    keys = [row_key(r) for r in next(iter(tables.values()))]
    for path, rows in tables.items():
        if [row_key(r) for r in rows] != keys:
            raise SystemExit(f"{path}: its rows are not in the order {keys}")
    return tables, keys


def means(rows: list[dict], column: str) -> str:
    """The mean of `column` over all rows, over the training designs' rows and over the held-out designs' rows, as
    three table cells."""
    def mean(picked: list[dict]) -> str:
        return f"{sum(r[column] for r in picked) / len(picked):.2f}"
    return " | ".join([mean(rows), mean([r for r in rows if r["designs"] == "seen"]),
                       mean([r for r in rows if r["designs"] == "unseen"])])


def main() -> None:
    here = Path(__file__).parent
    tables, keys = read_tables(sorted(here.rglob("table1*.json")))
    print("| file | mean (m) | training designs (m) | held-out designs (m) | rows ahead | " + " | ".join(keys) + " |")
    print("|---" * (len(keys) + 5) + "|")
    tripod = tables[here / "table1.json"]
    print(f"| tripod (`table1.json`) | {means(tripod, 'baseline')} | – | "
          + " | ".join(f"{r['baseline']:.2f}" for r in tripod) + " |")
    for path, rows in tables.items():
        ahead = sum(r["controller"] > r["baseline"] for r in rows)
        cells = " | ".join(f"{r['controller']:.2f}" for r in rows)
        print(f"| `{path.relative_to(here)}` | {means(rows, 'controller')} | {ahead} / {len(rows)} | {cells} |")


if __name__ == "__main__":
    main()
