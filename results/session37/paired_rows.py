"""Paired Table 1 comparison of two recipes over seeds: per row, how many seeds the first recipe is higher on and
by how much on average, and the same for the eight-row mean. Each pair is two `modbot compare` tables of one seed.

    python results/session37/paired_rows.py OPTION_1.json:CONTROL_1.json [OPTION_2.json:CONTROL_2.json ...]
"""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from table1_summary import row_key  # noqa: E402  (results/ holds scripts, not a package)


def rows(path: str) -> list[dict]:
    return json.loads(Path(path).read_text())["table"]


def main(pairs: list[str]) -> None:
    if not pairs:
        raise SystemExit(__doc__)
    tables = []
    for pair in pairs:
        option, sep, control = pair.partition(":")
        if not sep:
            raise SystemExit(f"{pair!r}: expected OPTION.json:CONTROL.json")
        tables.append((rows(option), rows(control)))
    keys = [row_key(r) for r in tables[0][0]]
    for (option_rows, control_rows), pair in zip(tables, pairs):
        for table in (option_rows, control_rows):
            if [row_key(r) for r in table] != keys:
                raise SystemExit(f"{pair}: its rows are not in the order {keys}")
    print(f"| row | option higher (of {len(tables)}) | mean difference (m) | option mean (m) | control mean (m) |")
    print("|---|---|---|---|---|")
    for i, name in enumerate(keys):
        diffs = [a[i]["controller"] - b[i]["controller"] for a, b in tables]
        mean_a = sum(a[i]["controller"] for a, _ in tables) / len(tables)
        mean_b = sum(b[i]["controller"] for _, b in tables) / len(tables)
        higher = sum(d > 0 for d in diffs)
        print(f"| {name} | {higher} | {sum(diffs) / len(diffs):+.2f} | {mean_a:.2f} | {mean_b:.2f} |")
    means = [(sum(r["controller"] for r in a) / len(a), sum(r["controller"] for r in b) / len(b)) for a, b in tables]
    diffs = [a - b for a, b in means]
    print(f"| eight-row mean | {sum(d > 0 for d in diffs)} | {sum(diffs) / len(diffs):+.2f} | "
          f"{sum(a for a, _ in means) / len(means):.2f} | {sum(b for _, b in means) / len(means):.2f} |")


if __name__ == "__main__":
    main(sys.argv[1:])
