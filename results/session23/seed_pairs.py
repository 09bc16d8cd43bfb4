"""Table 1 of the contact-input recipe against the shipped recipe on the same seeds, from the runs' ``table1.json``.

    python results/session23/seed_pairs.py

Prints, per seed, the mean of the eight Table 1 rows and of the four 10 cm rows, with and without the contact
inputs, then the means over the seeds that have both.
"""

from __future__ import annotations

import json
from pathlib import Path

RESULTS = Path(__file__).resolve().parents[1]
PAIRS = {  # seed: (with contact inputs, without: the shipped recipe)
    0: ("session23/s23-contact-s0", "session13/s13-yaw35"),
    2: ("session23/s23-contact-s2", "session13/s13-yaw35-s2"),
    3: ("session22/s22-contact-s3", "table1.json"),
    4: ("session23/s23-contact-s4", "session14/s14-yaw35-s4"),
}


def rows(path: str) -> list[float] | None:
    file = RESULTS / path if path.endswith(".json") else RESULTS / path / "table1.json"
    if not file.exists():
        return None
    return [r["controller"] for r in json.loads(file.read_text())["table"]]


def summary(table: list[float]) -> tuple[float, float]:
    """Mean of all eight rows and of the 10 cm rows (every second row, in ``modbot compare``'s order)."""
    return sum(table) / len(table), sum(table[1::2]) / len(table[1::2])


def main() -> None:
    print("| seed | with: mean | with: 10 cm rows | without: mean | without: 10 cm rows |")
    print("|---|---|---|---|---|")
    both = []
    for seed, (with_run, without_run) in PAIRS.items():
        a, b = rows(with_run), rows(without_run)
        if a is None or b is None:
            continue
        both.append((summary(a), summary(b)))
        print(f"| {seed} | {summary(a)[0]:.2f} | {summary(a)[1]:.2f} | {summary(b)[0]:.2f} | {summary(b)[1]:.2f} |")
    n = len(both)
    means = [sum(pair[k][j] for pair in both) / n for k in range(2) for j in range(2)]
    print(f"| mean of {n} | {means[0]:.2f} | {means[1]:.2f} | {means[2]:.2f} | {means[3]:.2f} |")


if __name__ == "__main__":
    main()
