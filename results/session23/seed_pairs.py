"""Table 1 of the contact-input recipe against the shipped recipe on the same seeds, from the runs' ``table1.json``.

    python results/session23/seed_pairs.py

Prints, per seed, the mean of the eight Table 1 rows and of the four 10 cm rows, with and without the contact
inputs, then the means over the seeds that have both.
"""

from __future__ import annotations

import json
from pathlib import Path

RESULTS = Path(__file__).resolve().parents[1]
PAIRS = {  # seed: (with contact inputs, without: the shipped recipe), Table 1 files under results/
    0: ("session23/s23-contact-s0/table1.json", "session13/s13-yaw35/table1.json"),
    2: ("session23/s23-contact-s2/table1.json", "session13/s13-yaw35-s2/table1.json"),
    3: ("session22/s22-contact-s3/table1.json", "table1.json"),
    4: ("session23/s23-contact-s4/table1.json", "session14/s14-yaw35-s4/table1.json"),
}


def summary(path: str) -> tuple[float, float] | None:
    """Mean of a Table 1's rows and of its 10 cm rows; None where the file is missing."""
    file = RESULTS / path
    if not file.exists():
        return None
    table = json.loads(file.read_text())["table"]
    tall = [r["controller"] for r in table if r["height_cm"] == 10]
    return sum(r["controller"] for r in table) / len(table), sum(tall) / len(tall)


def main() -> None:
    print("| seed | with: mean | with: 10 cm rows | without: mean | without: 10 cm rows |")
    print("|---|---|---|---|---|")
    both = []
    for seed, (with_run, without_run) in PAIRS.items():
        a, b = summary(with_run), summary(without_run)
        if a is None or b is None:
            continue
        both.append((a, b))
        print(f"| {seed} | {a[0]:.2f} | {a[1]:.2f} | {b[0]:.2f} | {b[1]:.2f} |")
    n = len(both)
    means = [sum(pair[k][j] for pair in both) / n for k in range(2) for j in range(2)]
    print(f"| mean of {n} | {means[0]:.2f} | {means[1]:.2f} | {means[2]:.2f} | {means[3]:.2f} |")


if __name__ == "__main__":
    main()
