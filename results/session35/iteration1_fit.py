"""Iteration 1 of the ``paper`` preset up to its model fit: the initial random data, a hash of it, the fit's loss.

Run from any tree (``git worktree add /tmp/wt/eacf7ff eacf7ff``, then
``PYTHONPATH=/tmp/wt/eacf7ff python results/session35/iteration1_fit.py /tmp/it1-eacf7ff``) to tell whether two
runs of one seed differ in their data or in their fit. The trainer's own classes do the work, so the loss is the
``model_val_loss`` of the run's first metrics row.
"""

import hashlib
import shutil
import sys
from pathlib import Path

import torch

from modbot.train.config import load_config
from modbot.train.trainer import Trainer


def data_digest(run_dir: Path) -> str:
    """SHA-1 over every saved data chunk's name and arrays, in name order."""
    digest = hashlib.sha1()
    for path in sorted((run_dir / "data").glob("*.pt")):
        chunk = torch.load(path, weights_only=True)
        digest.update(path.name.encode())
        for key in ("states", "actions", "heightmaps"):
            digest.update(torch.as_tensor(chunk[key]).numpy().tobytes())
    return digest.hexdigest()[:12]


def main() -> None:
    run_dir = Path(sys.argv[1])
    shutil.rmtree(run_dir, ignore_errors=True)
    trainer = Trainer(load_config("paper"), run_dir, progress=False)
    trainer.iteration = 1
    trainer.collect_initial()
    fit = trainer.fit_model()
    print(f"initial transitions {trainer.data_transitions}, data sha1 {data_digest(run_dir)}, "
          f"model validation loss {fit['best_val']:.7f}")


if __name__ == "__main__":
    main()
