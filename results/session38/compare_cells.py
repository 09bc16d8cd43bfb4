"""Which episodes two ``modbot compare`` tables of one protocol disagree on.

``python results/session38/compare_cells.py A.json B.json`` matches the cells of the two tables by controller kind
(policy or tripod), design, terrain and height, and prints every cell whose per-episode distances differ, with the
episodes that differ, then how many cells were compared and how many differ. Session 38 used it to show that two
compares of one checkpoint disagreed before the simulator rebuilt its world at reset, and agree since.
"""

import json
import sys


def cells(path: str) -> dict:
    table = json.load(open(path))
    return {(cell["controller"] == "tripod", cell["design"], cell["terrain"], cell["height_cm"]): cell
            for cell in table["cells"]}


def main() -> None:
    first, second = cells(sys.argv[1]), cells(sys.argv[2])
    common = sorted(set(first) & set(second))
    differing = [key for key in common if first[key]["distances"] != second[key]["distances"]]
    for key in differing:
        pairs = zip(first[key]["distances"], second[key]["distances"])
        episodes = [f"{k}: {a:.3f} / {b:.3f}" for k, (a, b) in enumerate(pairs) if a != b]
        kind = "tripod" if key[0] else "policy"
        print(f"{kind} {key[1]} {key[2]} {key[3]:g} cm — " + ", ".join(episodes))
    print(f"cells compared: {len(common)}, differing: {len(differing)}")


if __name__ == "__main__":
    main()
