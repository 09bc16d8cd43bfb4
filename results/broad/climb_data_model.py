"""Would a model with climbs in its data know a climb? A trial's last model, fitted on, with and without the tripod's.

    python results/broad/climb_data_model.py results/broad/sweeps/climb-arms/trials/paper-horizon-24-s0 \
        --out results/broad/climb-data-model/paper-horizon-24-s0.json

Takes a finished trial's kept data (``data/*.pt``, every transition the run collected) and the model of its last
iteration (``policy-latest.pt``), and fits that model further, with the trial's own model settings, in arms from
the same start: on the run's data alone, and on the run's data plus the tripod's episodes on the training designs'
stairs (8, 10 and 12 cm, terrain instances of seeds 100 on, which no run or evaluation uses), the baseline gait
that climbs, once and repeated ``--copies`` times (a larger share of the minibatches). Every fitted model, and the
model as it was, is then asked what ``results/broad/model_climb.py`` asks: the tripod's and the trial's policy's
held-out episodes on the 10 cm instance of seed 777, 12-step open-loop windows, forward progress at a riser and
height gain where the simulated tripod climbs. This is a model check, not a recipe: a run that adds climbs to its
data is a sweep arm. (Copies of an episode can fall on both sides of the fit's validation split; that only moves
which step's weights the fit keeps.) It holds the whole run's data and its mirror image in memory, 6-7 GB for a
40-iteration paper trial: run it alone, not beside a training run.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch
import yaml

from modbot import files
from modbot.control.parallel import EpisodeJob, run_jobs
from modbot.design.library import resolve_all
from modbot.learn import ModularDynamics
from modbot.learn.model.data import TrajectoryData
from modbot.learn.model.training import ModelTrainConfig, ModelTrainer
from modbot.learn.policy_file import load_chunk, load_policy_file

from model_climb import HEIGHT_CM, STEPS, TERRAIN, TERRAIN_SEED, ask

CLIMB_HEIGHTS_CM = (8.0, 10.0, 12.0)
CLIMB_EPISODES = 8  # per design and height
CLIMB_SEED = 100  # terrain instances 100, 101, ...: used by no run and no evaluation
FIT_STEPS = 2000


def load_run_data(trial: Path) -> list[TrajectoryData]:
    chunks = []
    for f in sorted((trial / "data").glob("*.pt")):
        d = load_chunk(f)
        chunks.append(TrajectoryData(d["design"], d["states"], d["actions"], d["heightmaps"]))
    return chunks


def tripod_climbs(designs: list[str]) -> list[TrajectoryData]:
    jobs = [EpisodeJob(design=d, terrain=TERRAIN, height_cm=h, controller="tripod", seed=k, steps=STEPS,
                       terrain_seed=CLIMB_SEED + k)
            for d in designs for h in CLIMB_HEIGHTS_CM for k in range(CLIMB_EPISODES)]
    return [TrajectoryData(j.design, t.states[None], t.actions[None], t.heightmaps[None])
            for j, t in zip(jobs, run_jobs(jobs, workers=1, desc="tripod climbs"))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("trial", type=Path, help="a finished sweep trial's folder, with its data/")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--copies", type=int, nargs="+", default=[1, 10],
                        help="arms with the tripod's climbs in the data this many times each (0: the run's data alone "
                             "is always an arm)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    config = yaml.safe_load((args.trial / "config.yaml").read_text())
    fit_config = ModelTrainConfig(**{**config["model"], "steps": FIT_STEPS})
    start = load_policy_file(args.trial / "policy-latest.pt")["model"]
    designs = resolve_all(config["designs"])
    run_data = load_run_data(args.trial)
    climbs = tripod_climbs([d.to_string() for d in designs])
    transitions = {"run": sum(c.actions.shape[0] * c.actions.shape[1] for c in run_data),
                   "tripod_climbs": sum(c.actions.shape[1] for c in climbs)}
    print(f"{args.trial.name}: {transitions['run']} transitions of the run's, {transitions['tripod_climbs']} of the "
          "tripod's climbs", flush=True)
    out = {"trial": args.trial.name, "fit_steps": FIT_STEPS, "transitions": transitions, "copies": args.copies,
           "climb_heights_cm": list(CLIMB_HEIGHTS_CM), "climb_episodes_per_design_and_height": CLIMB_EPISODES,
           "terrain": f"{TERRAIN} {HEIGHT_CM:g} cm", "terrain_seed": TERRAIN_SEED, "arms": {}}

    def figures(model: ModularDynamics) -> dict:  # the pooled figures only: the kept file holds no rows
        return {k: v for k, v in ask(args.trial / "policy-best.pt", designs, model).items() if k != "rows"}

    out["arms"]["last model"] = figures(ModularDynamics.from_checkpoint(start).eval())
    arms = [("fitted on the run's data", run_data)]
    arms += [(f"fitted with the tripod's climbs x{n}", run_data + climbs * n) for n in args.copies if n > 0]
    for arm, data in arms:
        model = ModularDynamics.from_checkpoint(start)
        t0 = time.perf_counter()
        history = ModelTrainer(model, fit_config).fit(data)
        model.eval()
        out["arms"][arm] = {**figures(model), "best_val": history["best_val"],
                            "fit_seconds": round(time.perf_counter() - t0, 1)}
    for arm, r in out["arms"].items():
        p, q = r["policy"], r["tripod"]
        print(f"{arm:<36} policy at a riser {100 * p['model_at_riser']:+.1f} / {100 * p['simulator_at_riser']:+.1f} cm;"
              f" tripod at a riser {100 * q['model_at_riser']:+.1f} / {100 * q['simulator_at_riser']:+.1f} cm; "
              f"tripod climbing, height gain {100 * q['model_rise_when_climbing']:+.1f} / "
              f"{100 * q['simulator_rise_when_climbing']:+.1f} cm", flush=True)
    files.write_text(args.out, json.dumps(out, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
