"""The fine-tune target's table, from the files ``results/finetune/finetune.sh`` writes.

    python results/finetune/finetune_table.py results/finetune wlllwl lwlwll llwllw lnllnl lwlnlw
    python results/finetune/finetune_table.py results/finetune/seeds --seeds 0-2 wlllwl lwlwll llwllw lnllnl lwlnlw
    python results/finetune/finetune_table.py results/finetune/seeds --seeds 0-4 \
        --against results/finetune/blind/seeds llnlll lllnll

Per design (on stairs): the demonstrator the gait search chose, the fine-tune's wall time, the 2 and 10 cm
distances of the fine-tuned policy, the shipped policy zero-shot, the tripod and the demonstrator, the 10 cm
ratio to the tripod, and the target's three parts: 10 cm >= 1.3x the tripod, above zero-shot, 2 cm no worse than
zero-shot. With ``--seeds``: one row per design with each seed's 10 cm ratio and how many seeds met the target
(seed 0 and the references are the files in the folder above, seed N's in FOLDER as DESIGN-stairs-sN-*).
``--seeds`` with ``--against OTHER`` compares two recipes run on the same seeds: per design the seed-paired
differences (FOLDER's fine-tune minus OTHER's) at 10 and 2 cm, with their 95 % t intervals
(``modbot.sweep.stats.paired``). A missing file, or ``--against`` without ``--seeds``, is one line on stderr and
exit 2.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from modbot.sweep.stats import paired

TARGET_RATIO = 1.3


def _row(path: Path, height: float) -> dict:
    rows = json.loads(path.read_text())
    for row in rows:
        if float(row["height_cm"]) == height:
            return row
    raise ValueError(f"{path}: no row at {height:g} cm")


def _seconds(path: Path) -> int:
    found = re.search(r"(\d+) s", path.read_text())
    if not found:
        raise ValueError(f"{path}: no wall time")
    return int(found.group(1))


def design_figures(folder: Path, design: str, tag: str = "", references: Path | None = None) -> dict:
    """One design's figures: ``tag`` names a seed's files (``-s1``), ``references`` the folder of the zero-shot,
    tripod and demonstrator files (default ``folder``)."""
    stem, ref = f"{design}-stairs", references or folder
    tuned = {h: _row(folder / f"{stem}{tag}-finetuned.json", h) for h in (2.0, 10.0)}
    zero = {h: _row(ref / f"{stem}-zero-shot.json", h) for h in (2.0, 10.0)}
    tripod = {h: _row(ref / f"{stem}-tripod.json", h) for h in (2.0, 10.0)}
    demo = {h: _row(ref / f"{stem}-demonstrator.json", h) for h in (2.0, 10.0)}
    ratio = tuned[10.0]["mean"] / tripod[10.0]["mean"]
    parts = {"1.3x": ratio >= TARGET_RATIO, "above zero-shot": tuned[10.0]["mean"] > zero[10.0]["mean"],
             "2 cm": tuned[2.0]["mean"] >= zero[2.0]["mean"]}
    return {"design": design, "demonstrator": demo[10.0]["controller"],
            "seconds": _seconds(folder / f"{stem}{tag}-time.txt"), "tuned": tuned, "zero": zero, "tripod": tripod,
            "demo": demo, "ratio": ratio, "parts": parts, "met": all(parts.values())}


def ratio_text(ratio: float) -> str:
    """``ratio`` to two decimals, or to three where two would put it on the other side of the target."""
    if (round(ratio, 2) >= TARGET_RATIO) != (ratio >= TARGET_RATIO):
        return f"{ratio:.3f}×"
    return f"{ratio:.2f}×"


def table(figures: list[dict]) -> str:
    lines = ["| design | demonstrator (gait search) | fine-tune (s) | 2 cm: fine-tuned / zero-shot / tripod / "
             "demonstrator (m) | 10 cm: fine-tuned / zero-shot / tripod / demonstrator (m) | 10 cm: fine-tuned ÷ "
             "tripod | risers passed at 10 cm: fine-tuned / zero-shot / tripod | target |",
             "|---|---|---|---|---|---|---|---|"]
    def cell(f: dict, h: float) -> str:
        return " / ".join(f"{f[k][h]['mean']:.2f}" for k in ("tuned", "zero", "tripod", "demo"))

    for f in figures:
        risers = " / ".join(f"{f[k][10.0]['passed_mean']:.1f}" for k in ("tuned", "zero", "tripod"))
        missed = [name for name, ok in f["parts"].items() if not ok]
        lines.append(f"| {f['design']} | `{f['demonstrator'].removeprefix('tripod:')}` | {f['seconds']} | "
                     f"{cell(f, 2.0)} | {cell(f, 10.0)} | {ratio_text(f['ratio'])} | {risers} | "
                     f"{'met' if f['met'] else 'missed: ' + ', '.join(missed)} |")
    return "\n".join(lines)


def seeds_table(folder: Path, designs: list[str], seeds: list[int]) -> str:
    """Seed 0 is the main run (``folder``'s parent, where the references are too); seed N is ``-sN`` in ``folder``."""
    lines = ["| design | 10 cm ÷ tripod, seed by seed | 2 cm: fine-tuned, seed by seed (zero-shot) (m) | "
             "fine-tune (s), slowest | seeds meeting the target |", "|---|---|---|---|---|"]
    for design in designs:
        runs = list(seed_runs(folder, design, seeds).values())
        ratios = " / ".join(ratio_text(r["ratio"]) for r in runs)
        near = " / ".join(f"{r['tuned'][2.0]['mean']:.2f}" for r in runs)
        lines.append(f"| {design} | {ratios} | {near} ({runs[0]['zero'][2.0]['mean']:.2f}) | "
                     f"{max(r['seconds'] for r in runs)} | {sum(r['met'] for r in runs)} of {len(runs)} |")
    return "\n".join(lines)


def seed_runs(folder: Path, design: str, seeds: list[int]) -> dict[int, dict]:
    """Each seed's figures: seed 0 from ``folder``'s parent (where the references are), seed N from ``folder``'s
    ``-sN`` files."""
    return {s: design_figures(folder.parent, design) if s == 0 else
            design_figures(folder, design, f"-s{s}", folder.parent) for s in seeds}


def paired_table(folder: Path, against: Path, designs: list[str], seeds: list[int]) -> str:
    """Per design, ``folder``'s fine-tunes minus ``against``'s on the same seeds, at 10 and 2 cm."""
    lines = ["| design | seeds | 10 cm: mean of each (m) | 10 cm: paired difference (95 % interval) (m) | "
             "2 cm: paired difference (95 % interval) (m) | seeds meeting the target: each |",
             "|---|---|---|---|---|---|"]
    for design in designs:
        runs, other = (seed_runs(f, design, seeds) for f in (folder, against))
        cells = []
        for height in (10.0, 2.0):
            diff = paired({s: r["tuned"][height]["mean"] for s, r in runs.items()},
                          {s: r["tuned"][height]["mean"] for s, r in other.items()})
            low, high = diff["ci"] or (float("nan"), float("nan"))
            cells.append(f"{diff['mean']:+.2f} ({low:+.2f} to {high:+.2f}), {diff['verdict']}")
        means = " / ".join(f"{sum(r['tuned'][10.0]['mean'] for r in x.values()) / len(x):.2f}" for x in (runs, other))
        met = " / ".join(f"{sum(r['met'] for r in x.values())} of {len(x)}" for x in (runs, other))
        lines.append(f"| {design} | {seeds[0]}–{seeds[-1]} | {means} | {cells[0]} | {cells[1]} | {met} |")
    return "\n".join(lines)


def seed_list(text: str) -> list[int]:
    first, _, last = text.partition("-")
    return list(range(int(first), int(last or first) + 1))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", type=Path)
    parser.add_argument("designs", nargs="+")
    parser.add_argument("--seeds", type=seed_list, help="fine-tune seeds, e.g. 1-2: the seed table")
    parser.add_argument("--against", type=Path, help="with --seeds: another recipe's seed folder, for the "
                        "seed-paired differences")
    args = parser.parse_args(argv)
    if args.against and not args.seeds:
        print("finetune_table: --against compares seed by seed: give --seeds too (e.g. --seeds 0-4)", file=sys.stderr)
        return 2
    try:
        if args.seeds and args.against:
            print(paired_table(args.folder, args.against, args.designs, args.seeds))
        elif args.seeds:
            print(seeds_table(args.folder, args.designs, args.seeds))
        else:
            print(table([design_figures(args.folder, d) for d in args.designs]))
    except (OSError, ValueError, KeyError) as err:
        print(f"finetune_table: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
