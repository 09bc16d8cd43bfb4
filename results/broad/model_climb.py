"""Does each trial's learned model know a climb? Its 12-step predictions on the training designs' 10 cm stairs.

    python results/broad/model_climb.py results/broad/sweeps/climb-arms --out results/broad/model-climb.json
    python results/broad/model_climb.py --from results/broad/model-climb.json   # the table of a kept file
    python results/broad/model_climb.py results/broad/sweeps/climb-data --arm paper-tripod-data --out ...  # one arm

For every finished trial of a sweep, ``modbot model-report``'s figures for the trial's own model (from its
``policy-best.pt``) on held-out episodes of its own policy and of the tripod, which climbs: the paper's three
training designs, 10 cm stairs on an instance no run trained on (seed 777), three perturbed starts of 200 steps
each, 12-step open-loop windows (the paper preset's horizon). Per trial and controller, pooled over the designs:
forward progress, model against simulator, in the windows that start at a riser, and the body's height gain in the
windows where the simulated body climbs (5 cm or more); beside them, the risers the trial's policy passed per
episode on the training designs' 10 cm stairs in its Table 1 evaluation, and the rank correlation over the trials
between those and the model's progress for the tripod at a riser. Printed as a Markdown table (model / simulator, cm);
``--out`` keeps every row, ``--from`` prints the table of a kept file without simulating.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch
from scipy.stats import spearmanr

from modbot import files
from modbot.design.library import resolve_all
from modbot.sweep.figures import climb_key
from modbot.sweep.report import climb_figures
from modbot.sweep.trial import TABLE, read_json
from modbot.train.model_report import model_report

DESIGNS = ("train",)
TERRAIN, HEIGHT_CM, TERRAIN_SEED = "stairs", 10.0, 777
EPISODES, STEPS, HORIZON = 3, 200, 12


def pooled(rows: list[dict], controller: str) -> dict:
    """One controller's windows over every design: window-weighted means of the split figures."""
    parts = [r[f"{HORIZON}_step_progress_by_controller"][controller] for r in rows]

    def mean(key: str, count: str) -> float | None:
        weights = [p[count] for p in parts if p[key] is not None]
        return float(np.average([p[key] for p in parts if p[key] is not None], weights=weights)) if weights else None

    out = {"windows": sum(p["windows"] for p in parts), "riser_windows": sum(p["riser_windows"] for p in parts),
           "climbing_windows": sum(p["climbing_windows"] for p in parts)}
    for key in ("model_at_riser", "simulator_at_riser"):
        out[key] = mean(key, "riser_windows")
    for key in ("model_rise_when_climbing", "simulator_rise_when_climbing"):
        out[key] = mean(key, "climbing_windows")
    return out


def ask(checkpoint: Path, designs, model=None) -> dict:
    """The checkpoint's model (or ``model``) on held-out episodes of the checkpoint's policy and of the tripod:
    ``{"policy": pooled figures, "tripod": pooled figures, "rows": model-report rows}``."""
    rows = model_report(checkpoint, designs, [TERRAIN], HEIGHT_CM, episodes=EPISODES, steps=STEPS, horizon=HORIZON,
                        seed=TERRAIN_SEED, workers=1, model=model, controllers=[str(checkpoint), "tripod"])
    return {"policy": pooled(rows, "policy"), "tripod": pooled(rows, "tripod"), "rows": rows}


def _cm(value: float | None) -> str:
    return "–" if value is None else f"{100 * value:+.1f}"


def table(out: dict) -> str:
    """The Markdown table of a report: per trial, model / simulator in cm, and the risers its policy passed."""
    lines = ["| trial | its policy at a riser | the tripod at a riser | the tripod climbing: height gain | "
             "risers passed |", "|---|---|---|---|---|"]
    for name, t in out["trials"].items():
        p, q, r = t["policy"], t["tripod"], t.get("risers_passed")
        lines.append(f"| {name} | {_cm(p['model_at_riser'])} / {_cm(p['simulator_at_riser'])} | "
                     f"{_cm(q['model_at_riser'])} / {_cm(q['simulator_at_riser'])} | "
                     f"{_cm(q['model_rise_when_climbing'])} / {_cm(q['simulator_rise_when_climbing'])} | "
                     f"{'–' if r is None else f'{r:.2f}'} |")
    pairs = [(t["tripod"]["model_at_riser"], t["risers_passed"]) for t in out["trials"].values()
             if t.get("risers_passed") is not None and t["tripod"]["model_at_riser"] is not None]
    if len(pairs) >= 3:
        rho = spearmanr(*zip(*pairs)).statistic
        lines.append(f"\nRank correlation over the {len(pairs)} trials, the model's progress for the tripod at a "
                     f"riser against the risers passed: {rho:+.2f}.")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sweep", type=Path, nargs="?", help="a sweep folder")
    parser.add_argument("--out", type=Path, help="write every row as JSON here")
    parser.add_argument("--from", dest="kept", type=Path, help="print the table of this kept file instead")
    parser.add_argument("--arm", help="only this arm's trials (its name, as in the sweep file); default: every trial")
    args = parser.parse_args()
    if args.kept is not None:
        print(table(json.loads(args.kept.read_text())))
        return
    if args.sweep is None or args.out is None:
        parser.error("give a sweep folder and --out, or --from FILE")
    torch.set_num_threads(1)
    trials = sorted(p.parent for p in (args.sweep / "trials").glob("*/table1.json"))
    if args.arm is not None:  # a trial is named ARM-sSEED
        trials = [t for t in trials if t.name.rsplit("-s", 1)[0] == args.arm]
    if not trials:
        parser.error(f"{args.sweep}: no finished trials" + (f" of arm {args.arm!r}" if args.arm else ""))
    designs = resolve_all(list(DESIGNS))
    out = {"designs": [d.to_string() for d in designs], "terrain": f"{TERRAIN} {HEIGHT_CM:g} cm",
           "terrain_seed": TERRAIN_SEED, "episodes": EPISODES, "steps": STEPS, "horizon": HORIZON, "trials": {}}
    for trial in trials:
        figures = ask(trial / "policy-best.pt", designs)
        passed = climb_figures(read_json(trial / TABLE))[0].get(climb_key("seen", "stairs"))
        out["trials"][trial.name] = {"policy": figures["policy"], "tripod": figures["tripod"],
                                     "risers_passed": passed, "rows": figures["rows"]}
        print(f"{trial.name}: done", file=sys.stderr, flush=True)
    files.write_text(args.out, json.dumps(out, indent=1))
    print(table(out))
    print(f"wrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
