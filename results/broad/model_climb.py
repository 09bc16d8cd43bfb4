"""Does each trial's learned model know a climb? Its 12-step predictions on the training designs' 10 cm stairs.

    python results/broad/model_climb.py results/broad/sweeps/climb-arms --out results/broad/model-climb.json

For every finished trial of a sweep, ``modbot model-report``'s figures for the trial's own model (from its
``policy-best.pt``) on held-out episodes of its own policy and of the tripod, which climbs: the paper's three
training designs, 10 cm stairs on an instance no run trained on (seed 777), three perturbed starts of 200 steps
each, 12-step open-loop windows (the paper preset's horizon). Per trial and controller, pooled over the designs:
forward progress, model against simulator, in the windows that start at a riser, and the body's height gain in the
windows where the simulated body climbs (5 cm or more). Printed as a table; ``--out`` keeps every row.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from modbot import files
from modbot.design.library import resolve_all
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


def _cm(value: float | None) -> str:
    return "–" if value is None else f"{100 * value:+.1f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sweep", type=Path, help="a sweep folder")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    torch.set_num_threads(1)
    trials = sorted(p.parent for p in (args.sweep / "trials").glob("*/table1.json"))
    if not trials:
        parser.error(f"{args.sweep}: no finished trials")
    designs = resolve_all(list(DESIGNS))
    out = {"designs": [d.to_string() for d in designs], "terrain": f"{TERRAIN} {HEIGHT_CM:g} cm",
           "terrain_seed": TERRAIN_SEED, "episodes": EPISODES, "steps": STEPS, "horizon": HORIZON, "trials": {}}
    print("trial                  | policy at a riser: model / sim (cm) | tripod at a riser: model / sim (cm) | "
          "tripod climbing: windows, height gain model / sim (cm)")
    for trial in trials:
        checkpoint = trial / "policy-best.pt"
        rows = model_report(checkpoint, designs, [TERRAIN], HEIGHT_CM, episodes=EPISODES, steps=STEPS,
                            horizon=HORIZON, seed=TERRAIN_SEED, workers=1,
                            controllers=[str(checkpoint), "tripod"])
        policy, tripod = pooled(rows, "policy"), pooled(rows, "tripod")
        out["trials"][trial.name] = {"policy": policy, "tripod": tripod, "rows": rows}
        print(f"{trial.name:<22} | {_cm(policy['model_at_riser'])} / {_cm(policy['simulator_at_riser'])} | "
              f"{_cm(tripod['model_at_riser'])} / {_cm(tripod['simulator_at_riser'])} | "
              f"{tripod['climbing_windows']}, {_cm(tripod['model_rise_when_climbing'])} / "
              f"{_cm(tripod['simulator_rise_when_climbing'])}", flush=True)
    files.write_text(args.out, json.dumps(out, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
