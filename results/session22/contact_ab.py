"""The dynamics model with and without its contact inputs, trained on one run's data and tested on the same held-out
episodes: does knowing where each foot is against the terrain let it see the robot stall at a riser?

    python results/session22/contact_ab.py RUN_DIR --out results/session22/contact-ab.json

The run's own model (trained through the run, 300 steps an iteration from the last) is tested on the same episodes
too. ``--which own`` skips the two fresh models.

Both fresh models get the run's own architecture and model-training settings (``contact_probes`` set to () and to the
given probes), the whole data set of the run's last iteration, and ``--steps`` gradient steps from scratch. Both are
then tested with ``modbot.train.model_report`` on fresh 10 cm stairs episodes of the run's best policy and of random
splines (the same seeds for both).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from modbot.design.library import resolve_all
from modbot.learn import ModularDynamics
from modbot.learn.data import TrajectoryData
from modbot.learn.dynamics import DynamicsConfig
from modbot.learn.model_training import ModelTrainConfig, ModelTrainer
from modbot.train.checkpoint import safe_load
from modbot.train.config import load_config
from modbot.train.model_report import format_report, model_report


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--probes", type=float, nargs="+", default=[0.075, 0.15], help="contact probe distances, m")
    ap.add_argument("--steps", type=int, default=3000, help="gradient steps per model")
    ap.add_argument("--height-cm", type=float, default=10.0)
    ap.add_argument("--which", choices=["all", "own"], default="all", help="own: only the run's own model")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    torch.set_num_threads(1)
    config = load_config(args.run_dir / "config.yaml")
    state = safe_load(args.run_dir / "run-state.pt")
    chunks = [safe_load(args.run_dir / name) for name in state["chunks"]] if args.which == "all" else []
    data = [TrajectoryData(c["design"], c["states"], c["actions"], c["heightmaps"]) for c in chunks]
    transitions = sum(d.states.shape[0] * (d.states.shape[1] - 1) for d in data)
    out = {"run_dir": str(args.run_dir), "iteration": int(state["iteration"]), "transitions": transitions,
           "steps": args.steps, "models": []}
    report = {"designs": resolve_all(["train"]), "terrains": ["stairs"], "height_cm": args.height_cm,
              "episodes": 3, "steps": 100, "horizon": 10, "workers": 2}
    own = model_report(args.run_dir / "policy-best.pt", **report)
    print("the run's own model:")
    print(format_report(own))
    out["models"].append({"model": "the run's own", "report": own})
    for probes in ((), tuple(args.probes)) if args.which == "all" else ():
        torch.manual_seed(config.seed)
        dyn = DynamicsConfig.model_validate({**config.dynamics.model_dump(), "contact_probes": probes})
        model = ModularDynamics(dyn)
        trainer = ModelTrainer(model, ModelTrainConfig.model_validate({**config.model.model_dump(),
                                                                       "steps": args.steps}))
        t0 = time.perf_counter()
        history = trainer.fit(data)
        rows = model_report(args.run_dir / "policy-best.pt", **report, model=model)
        print(f"contact_probes={list(probes)}: best validation loss {history['best_val']:.4f}, "
              f"{time.perf_counter() - t0:.0f} s")
        print(format_report(rows))
        out["models"].append({"model": f"fresh, contact_probes={list(probes)}", "best_val_loss": history["best_val"],
                              "report": rows})
    args.out.write_text(json.dumps(out, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
