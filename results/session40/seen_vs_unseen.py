"""How much better a run's model predicts data it trained on than data it never saw.

``python results/session40/seen_vs_unseen.py RUN_DIR ITERATION [BACK]`` loads the model of that iteration
(``RUN_DIR/policies/iterNNN.pt``, fitted on the data of iterations before it) and prints, per design, its one-step
loss (the fit's own loss, on every transition) on the data collected in each of the last ``BACK`` iterations
before it, which the fits trained on for one to ``BACK`` iterations, and on the data of the iteration itself, which
no fit has seen. With the fresh split each fit draws (``model.stable_split`` off), the validation loss a run logs is
mostly of the first kind; the gap is how much that flatters the model.
"""

import json
import sys
from collections import defaultdict
from pathlib import Path

import torch

from modbot.learn import ModelTrainConfig, ModelTrainer, ModularDynamics
from modbot.train.checkpoint import load_policy_file, safe_load


def chunk_loss(trainer: ModelTrainer, chunk: dict) -> tuple[float, int]:
    """One-step loss over every transition of a saved chunk, and the number of transitions."""
    states, actions, maps = (torch.as_tensor(chunk[k]) for k in ("states", "actions", "heightmaps"))
    pairs = torch.stack([states[:, :-1], states[:, 1:]], 2).flatten(0, 1)
    windows = (pairs, actions.flatten(0, 1).unsqueeze(1), torch.stack([maps[:, :-1], maps[:, 1:]], 2).flatten(0, 1))
    with torch.no_grad():
        return float(trainer.window_loss([chunk["design"]], [windows])), pairs.shape[0]


def main() -> None:
    run_dir, iteration = Path(sys.argv[1]), int(sys.argv[2])
    back = int(sys.argv[3]) if len(sys.argv) > 3 else 10
    model = ModularDynamics.from_checkpoint(load_policy_file(run_dir / "policies" / f"iter{iteration:03d}.pt")["model"])
    trainer = ModelTrainer(model.eval(), ModelTrainConfig(multistep_horizon=1))
    table: dict = defaultdict(dict)
    for it in range(iteration - back, iteration + 1):
        sums: dict = defaultdict(lambda: [0.0, 0])
        for path in sorted((run_dir / "data").glob(f"iter{it:03d}-*.pt")):
            chunk = safe_load(path)
            loss, n = chunk_loss(trainer, chunk)
            sums[chunk["design"]][0] += loss * n
            sums[chunk["design"]][1] += n
        for design, (total, n) in sums.items():
            table[design][it] = total / n
    for design, row in table.items():
        seen = [row[it] for it in range(iteration - back, iteration) if it in row]
        print(f"{design}: unseen (iteration {iteration}) {row[iteration]:.4f}; seen, newest to oldest "
              + " ".join(f"{row[it]:.4f}" for it in range(iteration - 1, iteration - back - 1, -1) if it in row)
              + f"; unseen / mean seen {row[iteration] / (sum(seen) / len(seen)):.2f}")
    print(json.dumps({"run": str(run_dir), "iteration": iteration, "loss": table}))


if __name__ == "__main__":
    main()
