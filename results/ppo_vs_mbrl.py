"""PPO against MBRL: distance against simulator steps, and the comparison at PPO's budget.

    python results/ppo_vs_mbrl.py PPO.csv MBRL_METRICS.csv [--mbrl-final M] [--mbrl-reduced DIR ...]
        [--mbrl-curve LABEL=METRICS.csv ...] [--png docs/ppo-vs-mbrl.png]

PPO.csv is a `modbot ppo --out` file (the paper's protocol at 2 and 10 cm on the training designs × terrains, at
intervals). MBRL_METRICS.csv is an MBRL run's metrics.csv: its per-iteration evaluation (4 starts per design ×
terrain at the curriculum's top level) against its simulated transitions (data_transitions: every step simulated
for training, evaluation episodes included, as they are training data) and its wall time (seconds_total summed).
``--mbrl-final M`` marks that run's final policy under the paper's protocol (M m at 2 cm, e.g. Table 1's training-
designs row) at its last step count; each ``--mbrl-reduced`` is a `modbot table2` trial folder whose policy was
evaluated with the protocol (its designs × terrains at 2 cm, table2-cells.json) and is drawn at its step count;
each ``--mbrl-curve LABEL=METRICS.csv`` is another MBRL run's own evaluation, drawn (e.g. one in another simulator
than the budget-defining run). Prints a markdown table: PPO at its last evaluation, the MBRL run at the same steps
and at the same wall time.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np


def read_ppo(path: Path) -> list[dict]:
    rows = list(csv.DictReader(path.open()))
    if not rows or "dist_2cm" not in rows[0]:
        raise ValueError(f"{path}: not a `modbot ppo` CSV (no dist_2cm column)")
    return [{k: float(v) for k, v in r.items()} for r in rows]


def read_mbrl(path: Path) -> list[dict]:
    rows = list(csv.DictReader(path.open()))
    if not rows or "data_transitions" not in rows[0]:
        raise ValueError(f"{path}: not a training metrics.csv (no data_transitions column)")
    out, wall = [], 0.0
    for r in rows:
        wall += float(r["seconds_total"])
        out.append({"iteration": int(r["iteration"]), "steps": float(r["data_transitions"]), "wall_s": wall,
                    "eval": float(r["eval_distance"]), "height_cm": float(r["curriculum_height_cm"])})
    return out


def reduced_point(folder: Path) -> tuple[float, float] | None:
    cells = json.loads((folder / "table2-cells.json").read_text())
    own = {tuple(c) for c in cells["kinds"]["train designs + train envs"]}
    values = [r["mean"] for r in cells["cells"] if (r["design"], r["terrain"]) in own and r["height_cm"] == 2.0]
    metrics = read_mbrl(folder / "metrics.csv")
    return (metrics[-1]["steps"], float(np.mean(values))) if values else None


def at(rows: list[dict], key: str, value: float) -> dict | None:
    """The last row with rows[key] <= value."""
    picked = [r for r in rows if r[key] <= value]
    return picked[-1] if picked else None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("ppo", type=Path)
    p.add_argument("mbrl", type=Path)
    p.add_argument("--mbrl-final", type=float, default=None)
    p.add_argument("--mbrl-reduced", type=Path, action="append", default=[])
    p.add_argument("--mbrl-curve", action="append", default=[], metavar="LABEL=METRICS.csv")
    p.add_argument("--mbrl-label", default="MBRL (shipped run)", help="the MBRL_METRICS run's name on the plot")
    p.add_argument("--mbrl-final-label", default="MBRL final policy, protocol at 2 cm",
                   help="the --mbrl-final point's name on the plot")
    p.add_argument("--png", type=Path, default=None)
    args = p.parse_args(argv)
    try:
        curves = []
        for item in args.mbrl_curve:
            label, sep, path = item.partition("=")
            if not sep or not label or not path:
                raise ValueError(f"--mbrl-curve {item!r}: expected LABEL=METRICS.csv")
            curves.append((label, read_mbrl(Path(path))))
        ppo, mbrl = read_ppo(args.ppo), read_mbrl(args.mbrl)
        reduced = [pt for pt in (reduced_point(f) for f in args.mbrl_reduced) if pt is not None]
    except (OSError, ValueError, KeyError) as err:
        print(f"ppo_vs_mbrl: {err}", file=sys.stderr)
        return 2
    last = ppo[-1]
    same_steps, same_wall = at(mbrl, "steps", last["steps"]), at(mbrl, "wall_s", last["wall_s"])
    print("| | simulator steps | wall time (s) | distance (m) | measured on |")
    print("|---|---|---|---|---|")
    print(f"| PPO, last evaluation | {last['steps']:,.0f} | {last['wall_s']:,.0f} | 2 cm: {last['dist_2cm']:.2f}; "
          f"10 cm: {last.get('dist_10cm', float('nan')):.2f} | protocol, training designs × terrains |")
    best = max(ppo, key=lambda r: r["dist_2cm"])
    print(f"| PPO, best evaluation | {best['steps']:,.0f} | {best['wall_s']:,.0f} | 2 cm: {best['dist_2cm']:.2f}; "
          f"10 cm: {best.get('dist_10cm', float('nan')):.2f} | protocol, training designs × terrains |")
    for label, row in (("MBRL at the same steps", same_steps), ("MBRL at the same wall time", same_wall)):
        if row is None:
            print(f"| {label} | – | – | – | its first iteration already took more |")
        else:
            print(f"| {label} (iteration {row['iteration']}) | {row['steps']:,.0f} | {row['wall_s']:,.0f} | "
                  f"{row['eval']:.2f} at {row['height_cm']:g} cm | its own evaluation, curriculum top level |")
    for steps, value in reduced:
        print(f"| MBRL, reduced preset (table2 dJ-eJ) | {steps:,.0f} | – | 2 cm: {value:.2f} | protocol |")
    if args.mbrl_final is not None:
        print(f"| MBRL, final policy | {mbrl[-1]['steps']:,.0f} | {mbrl[-1]['wall_s']:,.0f} | 2 cm: "
              f"{args.mbrl_final:.2f} | protocol (Table 1) |")
    if args.mbrl_final is not None:
        reached = next((r for r in ppo if r["dist_2cm"] >= args.mbrl_final), None)
        print()
        print(f"PPO reached the MBRL policy's {args.mbrl_final:.2f} m at 2 cm after {reached['steps']:,.0f} steps"
              if reached else f"PPO did not reach the MBRL policy's {args.mbrl_final:.2f} m at 2 cm within "
              f"{last['steps']:,.0f} steps (best {best['dist_2cm']:.2f} m)")
    if args.png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(8, 4.5))
        xs = [r["steps"] for r in ppo]
        ax.plot(xs, [r["dist_2cm"] for r in ppo], "o-", color="tab:red", label="PPO, protocol at 2 cm")
        if "dist_10cm" in ppo[0]:
            ax.plot(xs, [r["dist_10cm"] for r in ppo], "s--", color="tab:red", alpha=0.6,
                    label="PPO, protocol at 10 cm")
        ax.plot([r["steps"] for r in mbrl], [r["eval"] for r in mbrl], "-", color="tab:blue",
                label=f"{args.mbrl_label}, own eval at its curriculum level")
        for (label, rows), colour in zip(curves, ("tab:purple", "tab:orange", "tab:brown", "tab:olive")):
            ax.plot([r["steps"] for r in rows], [r["eval"] for r in rows], "-", color=colour,
                    label=f"{label}, own eval at its curriculum level")
        if reduced:
            ax.plot([s for s, _ in reduced], [v for _, v in reduced], "D", color="tab:green",
                    label="MBRL, table2 preset (dJ-eJ), protocol at 2 cm")
        if args.mbrl_final is not None:
            ax.plot([mbrl[-1]["steps"]], [args.mbrl_final], "*", ms=14, color="tab:blue",
                    label=args.mbrl_final_label)
        ax.axvline(last["steps"], color="grey", lw=0.8, ls=":")
        ax.set_xscale("symlog", linthresh=1e4)
        ax.set_xlim(left=0, right=max(mbrl[-1]["steps"], last["steps"]) * 1.3)
        ax.set_xlabel("simulator steps")
        ax.set_ylabel("distance in 200 steps (m)")
        ax.set_title("PPO vs MBRL on the same simulator, designs, terrains and reward")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper left")
        fig.tight_layout()
        fig.savefig(args.png, dpi=110)
        print(f"wrote {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
