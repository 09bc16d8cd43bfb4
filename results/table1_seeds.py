"""One recipe over several seeds: the Table 1 files of its runs side by side, row by row, with the mean and the
spread (smallest to largest) over the runs and the tripod's figure in the first file, as a markdown table for
docs/results.md. A recipe change read on one seed is only as good as this spread is small.

    python results/table1_seeds.py results/session39/s38-paper/table1.json results/session42/s42-preset-s3/table1.json
"""

import argparse
from pathlib import Path

from table1_summary import read_tables


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("tables", nargs="+", type=Path, help="Table 1 files (`modbot compare --out`) of one recipe")
    args = parser.parse_args()
    missing = [str(path) for path in args.tables if not path.is_file()]
    if missing:
        parser.error(f"tables: no such file: {', '.join(missing)}")
    tables, keys = read_tables(args.tables)
    names = [path.parent.name if path.name == "table1.json" else str(path) for path in tables]
    print("| row | " + " | ".join(names) + " | mean (m) | spread (m) | tripod (m) |")
    print("|---" * (len(names) + 4) + "|")
    columns = list(tables.values())
    for i, key in enumerate(keys):
        values = [rows[i]["controller"] for rows in columns]
        print(f"| {key} | " + " | ".join(f"{v:.2f}" for v in values)
              + f" | {sum(values) / len(values):.2f} | {min(values):.2f} to {max(values):.2f}"
              + f" | {columns[0][i]['baseline']:.2f} |")


if __name__ == "__main__":
    main()
