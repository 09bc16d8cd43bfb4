"""Does weighing the model's yaw error up make it predict the policy's turning better?

From a finished (or stopped) run with per-iteration policies: fit two fresh models on the run's data up to
iteration N-1 (plain, and with ``body_field_weights`` {yaw: W, wz: W}), then roll iteration N's policy through
each from the start states of iteration N's eval episodes (flat ground) and compare x and yaw after k steps with
what the simulator recorded. Prints the mean absolute error of each.

    python results/session5/yaw_weight.py RUN_DIR N [W] [STEPS]
"""
import sys

import torch
import yaml

from modbot.learn import DynamicsConfig, ModelTrainConfig, ModelTrainer, ModularDynamics, TrajectoryData
from modbot.learn import ModularPolicy, compile_batch
from modbot.learn.frames import X, YAW, wrap_angle
from modbot.learn.model_rollout import rollout
from modbot.terrain import TorchHeightGrid, make_terrain
from modbot.train.checkpoint import load_policy_file, safe_load

run, n = sys.argv[1], int(sys.argv[2])
weight = float(sys.argv[3]) if len(sys.argv) > 3 else 10.0
steps = int(sys.argv[4]) if len(sys.argv) > 4 else 1500
torch.manual_seed(0)
config = yaml.safe_load(open(f"{run}/config.yaml"))
state = safe_load(f"{run}/run-state.pt")
chunks = [name for name in state["chunks"] if name.startswith("data/initial") or int(name[9:12]) < n]
datasets = []
for name in chunks:
    c = safe_load(f"{run}/{name}")
    datasets.append(TrajectoryData(c["design"], c["states"], c["actions"], c["heightmaps"]))
tests = [safe_load(f"{run}/{name}") for name in state["chunks"]
         if name.startswith(f"data/iter{n:03d}-") and name.endswith("-200.pt")]
policy = ModularPolicy.from_checkpoint(load_policy_file(f"{run}/policies/iter{n:03d}.pt")["policy"]).eval()
flat = TorchHeightGrid(make_terrain("flat", 0.0, 0).grid)
print(f"{run}: {len(datasets)} chunks before iteration {n}, {steps} model steps, yaw/wz weight {weight}")
for label, extra in (("plain", {}), (f"yaw x{weight:g}", {"body_field_weights": {"yaw": weight, "wz": weight}})):
    torch.manual_seed(0)
    model = ModularDynamics(DynamicsConfig.model_validate({**config["dynamics"], **extra}))
    result = ModelTrainer(model, ModelTrainConfig.model_validate(config["model"])).fit(datasets, steps=steps)
    model.eval()
    line = []
    for c in tests:
        sim = torch.as_tensor(c["states"], dtype=torch.float32)
        graph = compile_batch([c["design"]], sim.shape[0])
        with torch.no_grad():
            res = rollout(model, policy, graph, flat.sample, graph.pack_state([sim[:, 0]]), None, 24,
                          deterministic=True, keep_states=True)
        for k in (12, 24):
            dx = (res.states[k]["body"][:, X] - res.states[0]["body"][:, X]) - (sim[:, k, X] - sim[:, 0, X])
            dyaw = wrap_angle((res.states[k]["body"][:, YAW] - res.states[0]["body"][:, YAW])
                              - (sim[:, k, YAW] - sim[:, 0, YAW]))
            line.append(f"{c['design']} k={k}: |x err| {dx.abs().mean():.3f} |yaw err| {dyaw.abs().mean():.3f}")
    print(f"{label}: val loss {result['best_val']:.4f}\n  " + "\n  ".join(line))
