"""Does a policy steer against a turn its gyro reports? Roll each policy deterministically through one learned
model (flat ground, one-step latency, zero hidden state) from the start states of a run's eval episodes, with every
imagined body turned at a fixed rate (``yaw_drift``, rad/s) that its gyro reads, and print the mean yaw the model
predicts from the policy's own commands (the total turn minus the drift's) after k steps. A policy that steers
back turns against the drift: negative for +drift, positive for -drift.

    python results/session25/drift_response.py MODEL_POLICY_FILE START_ITERATION_DATA_GLOB POLICY_FILE [...]
"""
import glob
import sys

import torch

from modbot.learn import ModularDynamics, ModularPolicy, compile_batch
from modbot.learn.frames import YAW
from modbot.learn.model_rollout import rollout
from modbot.terrain import TorchHeightGrid, make_terrain
from modbot.train.checkpoint import safe_load

torch.set_num_threads(1)
DT, STEPS, DRIFTS = 1 / 12, (12, 24, 48), (-0.3, 0.0, 0.3)
model = ModularDynamics.from_checkpoint(safe_load(sys.argv[1])["model"]).eval()
flat = TorchHeightGrid(make_terrain("flat", 0.0, 0).grid)
chunks = [safe_load(p) for p in sorted(glob.glob(sys.argv[2]))]
for policy_file in sys.argv[3:]:
    policy = ModularPolicy.from_checkpoint(safe_load(policy_file)["policy"]).eval()
    for chunk in chunks:
        sim = torch.as_tensor(chunk["states"], dtype=torch.float32)
        graph = compile_batch([chunk["design"]], sim.shape[0])
        cells = []
        for drift in DRIFTS:
            with torch.no_grad():
                res = rollout(model, policy, graph, flat.sample, graph.pack_state([sim[:, 0]]), None, max(STEPS),
                              deterministic=True, keep_states=True, yaw_drift=torch.full((sim.shape[0],), drift))
            own = [float((res.states[k]["body"][:, YAW] - res.states[0]["body"][:, YAW] - drift * k * DT).mean())
                   for k in STEPS]
            cells.append(f"drift {drift:+.1f}: " + " ".join(f"{v:+.2f}" for v in own))
        print(f"{policy_file} {chunk['design']} ({sim.shape[0]} starts), own yaw after {STEPS} steps (rad): "
              + " | ".join(cells))
