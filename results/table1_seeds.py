"""One recipe over several seeds: the Table 1 files of its runs side by side, row by row, with the mean, the standard
deviation and the spread (smallest to largest) over the runs and the tripod's figure in the first file, and a last
line for the mean of the eight rows, as a markdown table for docs/results.md. A recipe change read on one seed is only
as good as this spread is small.

    python results/table1_seeds.py results/table1/paper-seed2.json results/table1/paper-seed3.json
"""

import argparse
import statistics
from pathlib import Path

from table1_summary import mean, read_tables


def line(name: str, values: list[float], tripod: float) -> str:
    sd = f"{statistics.stdev(values):.2f}" if len(values) > 1 else "–"
    return (f"| {name} | " + " | ".join(f"{v:.2f}" for v in values)
            + f" | {mean(values):.2f} | {sd} | {min(values):.2f} to {max(values):.2f} | {tripod:.2f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("tables", nargs="+", type=Path, help="Table 1 files (`modbot compare --out`) of one recipe")
    args = parser.parse_args()
    missing = [str(path) for path in args.tables if not path.is_file()]
    if missing:
        parser.error(f"tables: no such file: {', '.join(missing)}")
    tables, keys = read_tables(args.tables)
    columns = list(tables.values())
    print("| row | " + " | ".join(path.stem for path in tables) + " | mean (m) | sd (m) | spread (m) | tripod (m) |")
    print("|---" * (len(columns) + 5) + "|")
    for i, key in enumerate(keys):
        print(line(key, [rows[i]["controller"] for rows in columns], columns[0][i]["baseline"]))
    print(line("mean of the eight rows", [mean([r["controller"] for r in rows]) for rows in columns],
               mean([r["baseline"] for r in columns[0]])))


if __name__ == "__main__":
    main()
