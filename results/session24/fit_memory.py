"""One model fit (mirror images, newest share, 3-step windows) with the modbot on the path: its last losses and how
far the fit raised the process's peak RSS. Session 24 ran it under the tree before and after the fit stopped
copying the data (``PYTHONPATH=TREE python results/session24/fit_memory.py [--big]``, from TREE) to check that the
losses are the same and to measure the memory.
"""

import argparse
import json
import resource
import sys

import torch

sys.path.insert(0, "tests")
from test_learn_core import TINY, synthetic_trajectories  # noqa: E402

from modbot.learn import DynamicsConfig, ModelTrainConfig, ModelTrainer, ModularDynamics  # noqa: E402

parser = argparse.ArgumentParser(description=__doc__)
parser.add_argument("--big", action="store_true", help="3,000 trajectories per dataset and 3 steps (memory)")
big = parser.parse_args().big
torch.set_num_threads(1)
n = 3000 if big else 12
data = [synthetic_trajectories(p, n, 16, seed=s) for s, p in enumerate(["lwllwl", "wlllwl", "lwllwl", "llwwll"])]
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
torch.manual_seed(0)
cfg = ModelTrainConfig(steps=3 if big else 40, batch_size=32, multistep_horizon=3, val_fraction=0.2, eval_every=10,
                       mirror_data=True, recent_share=0.5, recent_transitions=100)
history = ModelTrainer(ModularDynamics(DynamicsConfig(gnn=TINY)), cfg).fit(data)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"train_loss": history["train_loss"][-3:], "val_loss": history["val_loss"][-2:],
                  "data_MB": sum(d.heightmaps.numel() + d.states.numel() + d.actions.numel() for d in data) * 4e-6,
                  "fit_peak_growth_MB": (peak - base) / 1e3}))
