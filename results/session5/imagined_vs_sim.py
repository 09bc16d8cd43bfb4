"""The learned model against the simulator on the policy's own episodes: from the start states of the last
iteration's eval episodes (flat ground), roll the run's latest policy deterministically through the run's latest
model (zero hidden state, one-step latency, as in simulation) and print the mean change of x and yaw after k steps
next to what the simulator recorded.

    python results/session5/imagined_vs_sim.py RUN_DIR
"""
import glob
import sys

import torch

from modbot.learn import ModularDynamics, ModularPolicy, compile_batch
from modbot.learn.frames import X, YAW
from modbot.learn.model_rollout import rollout
from modbot.terrain import TorchHeightGrid, make_terrain
from modbot.train.checkpoint import safe_load

torch.set_num_threads(1)
run = sys.argv[1]
state = safe_load(f"{run}/run-state.pt")
iteration = int(state["iteration"])
model = ModularDynamics.from_checkpoint(state["model"]).eval()
policy = ModularPolicy.from_checkpoint(state["policy"]).eval()
flat = TorchHeightGrid(make_terrain("flat", 0.0, 0).grid)
for path in sorted(glob.glob(f"{run}/data/iter{iteration:03d}-*-200.pt")):
    chunk = safe_load(path)
    sim = torch.as_tensor(chunk["states"], dtype=torch.float32)  # (episodes, steps + 1, state)
    graph = compile_batch([chunk["design"]], sim.shape[0])
    with torch.no_grad():
        res = rollout(model, policy, graph, flat.sample, graph.pack_state([sim[:, 0]]), None, 48,
                      deterministic=True, keep_states=True)
    cells = []
    for k in (6, 12, 24, 48):
        imagined = res.states[k]["body"] - res.states[0]["body"]
        real = sim[:, k] - sim[:, 0]
        cells.append(f"k={k}: x {imagined[:, X].mean():+.2f}/{real[:, X].mean():+.2f} "
                     f"yaw {imagined[:, YAW].mean():+.2f}/{real[:, YAW].mean():+.2f}")
    print(f"iteration {iteration} {chunk['design']} (model/sim, {sim.shape[0]} episodes): " + " | ".join(cells))
