"""The kept Table 1 files (results/table1/*.json, each a `modbot compare --out`) one line each: the mean of the eight
rows, of the four rows of the training designs and of the four of the held-out designs, the rows ahead of the tripod,
and the rows themselves in `modbot compare`'s order, as a markdown table for docs/results.md. The first line is the
tripod, the baseline of the shipped policy's table (table1/shipped.json).

    python results/table1_summary.py [TABLE1.json ...]
"""

import argparse
import json
import sys
from pathlib import Path
from typing import NoReturn

from modbot.sweep.figures import row_key

HERE = Path(__file__).resolve().parent
SHIPPED = HERE / "table1" / "shipped.json"


def fail(message: str) -> NoReturn:
    """Bad input: one line naming it on stderr, exit status 2, nothing written."""
    print(message, file=sys.stderr)
    raise SystemExit(2)


def read_tables(paths: list[Path]) -> tuple[dict[Path, list[dict]], list[str]]:
    """The Table 1 rows of each file and the row keys they share; exits naming a file that is missing, is not a
    Table 1 file, or has its rows out of order."""
    tables = {}
    for path in paths:
        if not path.is_file():
            fail(f"{path}: no such file")
        try:
            tables[path] = json.loads(path.read_text())["table"]
        except (json.JSONDecodeError, KeyError, TypeError):
            fail(f"{path}: not a Table 1 file (`modbot compare --out`: a JSON object with a 'table' list)")
    keys = [row_key(r) for r in next(iter(tables.values()))]
    for path, rows in tables.items():
        if [row_key(r) for r in rows] != keys:
            fail(f"{path}: its rows are not in the order {keys}")
    return tables, keys


def mean(values: list[float]) -> float:
    return sum(values) / len(values)


def means(rows: list[dict], column: str) -> str:
    """The mean of `column` over all rows, over the training designs' rows and over the held-out designs' rows, as
    three table cells."""
    def cell(picked: list[dict]) -> str:
        return f"{mean([r[column] for r in picked]):.2f}"
    return " | ".join([cell(rows), cell([r for r in rows if r["designs"] == "seen"]),
                       cell([r for r in rows if r["designs"] == "unseen"])])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("tables", nargs="*", type=Path,
                        help="Table 1 files (default: every results/table1/*.json, the shipped policy's first)")
    args = parser.parse_args()
    paths = args.tables or [SHIPPED] + sorted(p for p in (HERE / "table1").glob("*.json") if p != SHIPPED)
    tables, keys = read_tables(paths)
    print("| table | mean (m) | training designs (m) | held-out designs (m) | rows ahead | " + " | ".join(keys) + " |")
    print("|---" * (len(keys) + 5) + "|")
    tripod = next(iter(tables.values()))
    print(f"| tripod | {means(tripod, 'baseline')} | – | " + " | ".join(f"{r['baseline']:.2f}" for r in tripod) + " |")
    for path, rows in tables.items():
        ahead = sum(r["controller"] > r["baseline"] for r in rows)
        cells = " | ".join(f"{r['controller']:.2f}" for r in rows)
        print(f"| `{path.stem}` | {means(rows, 'controller')} | {ahead} / {len(rows)} | {cells} |")


if __name__ == "__main__":
    main()
