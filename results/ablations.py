"""Every recipe change measured on the way to the shipped policy (results/ablations.csv) as the markdown table of
docs/results.md. Each row's effect columns must be the mean over its seeds of (with - without), from the per-seed
Table 1 means beside them; a row whose figures do not add up is refused, naming the row.

    python results/ablations.py [ABLATIONS.csv]
"""

import argparse
import csv
import sys
from pathlib import Path
from typing import NoReturn

HERE = Path(__file__).resolve().parent
COLUMNS = ["idea", "setting", "seeds", "control", "table1_mean_m", "control_table1_mean_m", "effect_table1_mean_m",
           "held_out_mean_m", "control_held_out_mean_m", "effect_held_out_m", "verdict", "note"]


def fail(message: str) -> NoReturn:
    """Bad input: one line naming it on stderr, exit status 2, nothing written."""
    print(message, file=sys.stderr)
    raise SystemExit(2)


def figures(cell: str) -> list[float]:
    return [float(x) for x in cell.split()]


def mean_difference(with_cell: str, without_cell: str) -> str:
    """The effect cell that the per-seed figures give ("" where the row has no Table 1)."""
    with_, without = figures(with_cell), figures(without_cell)
    if len(with_) != len(without):
        raise ValueError(f"{len(with_)} figures with the change against {len(without)} without")
    if not with_:
        return ""
    return f"{sum(a - b for a, b in zip(with_, without, strict=True)) / len(with_):+.2f}"


def check(row: dict, number: int) -> None:
    """Exits naming the row when its effect columns are not what its per-seed figures give."""
    try:
        figured = figures(row["table1_mean_m"])
        if figured and len(figured) != len(row["seeds"].split()):
            raise ValueError(f"{len(figured)} Table 1 means for the seeds {row['seeds']!r}")
        for effect, with_, without in (("effect_table1_mean_m", "table1_mean_m", "control_table1_mean_m"),
                                       ("effect_held_out_m", "held_out_mean_m", "control_held_out_mean_m")):
            expected = mean_difference(row[with_], row[without])
            if row[effect] != expected:
                raise ValueError(f"{effect} is {row[effect]!r}, its figures give {expected!r}")
    except ValueError as err:
        fail(f"ablations row {number} ({row['idea']}): {err}")


def read(path: Path) -> list[dict]:
    if not path.is_file():
        fail(f"{path}: no such file")
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames != COLUMNS:
            fail(f"{path}: columns must be {', '.join(COLUMNS)}")
        rows = list(reader)
    for number, row in enumerate(rows, start=1):
        check(row, number)
    return rows


def pairs(row: dict) -> str:
    """Per seed, the Table 1 mean with the change / without it."""
    with_, without = row["table1_mean_m"].split(), row["control_table1_mean_m"].split()
    return "; ".join(f"{a} / {b}" for a, b in zip(with_, without, strict=True)) or "–"


def markdown(rows: list[dict]) -> str:
    lines = ["| idea | setting | seeds | Table 1 mean, with / without (m) | effect on the mean (m) "
             "| effect on held-out rows (m) | verdict |",
             "|---|---|---|---|---|---|---|"]
    for row in rows:
        verdict = f"{row['verdict']}; {row['note']}" if row["note"] else row["verdict"]
        lines.append(f"| {row['idea']} | `{row['setting']}` | {row['seeds']} | {pairs(row)} "
                     f"| {row['effect_table1_mean_m'] or '–'} | {row['effect_held_out_m'] or '–'} | {verdict} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("csv", nargs="?", type=Path, default=HERE / "ablations.csv", help="the ablations file")
    args = parser.parse_args()
    sys.stdout.write(markdown(read(args.csv)) + "\n")


if __name__ == "__main__":
    main()
