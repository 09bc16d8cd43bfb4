"""Session 11 diagnostic: does a multi-step model loss take away the model's under-prediction of forward progress?

Starts from the shipped checkpoint's model, fits it ``--steps`` more steps on a run's whole data set with the
one-step loss (H = 1) and with a multi-step loss (H = 4), same seed and steps, and writes each as a copy of the
checkpoint with that model, for ``modbot model-report``. Run from the repository root:

    python results/session11/multistep_progress.py runs/s11-cont --out runs/s11-multistep
"""

import argparse
from pathlib import Path

import torch

from modbot.learn import ModelTrainer, ModularDynamics
from modbot.learn.data import TrajectoryData
from modbot.learn.model_training import ModelTrainConfig
from modbot.train.checkpoint import atomic_save, safe_load

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("run_dir", type=Path, help="run directory whose data/ chunks to fit on")
parser.add_argument("--checkpoint", type=Path, default=Path("checkpoints/modbot-paper.pt"))
parser.add_argument("--steps", type=int, default=600)
parser.add_argument("--out", type=Path, required=True)
args = parser.parse_args()
torch.set_num_threads(2)

state = safe_load(args.run_dir / "run-state.pt")
chunks = [safe_load(args.run_dir / name) for name in state["chunks"]]
data = [TrajectoryData(c["design"], c["states"], c["actions"], c["heightmaps"]) for c in chunks]
print(f"{len(data)} chunks, {sum(d.states.shape[0] * (d.states.shape[1] - 1) for d in data)} transitions")
shipped = safe_load(args.checkpoint)
args.out.mkdir(parents=True, exist_ok=True)
for horizon in (1, 4):
    model = ModularDynamics.from_checkpoint(shipped["model"])
    config = ModelTrainConfig(steps=args.steps, batch_size=512, multistep_horizon=horizon, mirror_data=True,
                              eval_every=100)
    history = ModelTrainer(model, config).fit(data)
    print(f"H={horizon}: best validation loss {history['best_val']:.4f} in {history['seconds']:.0f} s")
    atomic_save({**shipped, "model": model.to_checkpoint()}, args.out / f"model-h{horizon}.pt")
