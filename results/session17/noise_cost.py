"""How much imagined reward the policy gives up for action noise: the trade the entropy bonus sets.

Loads a run (its model, policy and start states after its last iteration), holds the policy's action std fixed at
each value given, and rolls the policy through the model from the run's validation start states (``horizon``
steps, the run's reward), averaging the summed reward over several noise draws. With entropy bonus ``c`` the
policy's best std maximises ``R(std) + c * log(std)`` (the bonus is ``c`` times the mean Gaussian entropy of the
action entries), so the slope ``-dR / dlog(std)`` between two stds is the entropy weight at which the policy would
keep a std between them.

    python results/session17/noise_cost.py RUN_DIR_COPY --std 0.02 0.05 0.1 0.2 --out noise_cost.json

RUN_DIR_COPY is written to (resuming a run logs an event), so give it a copy of the run directory.
"""

from __future__ import annotations

import argparse
import copy
import json
import math

import torch
import yaml

from modbot.learn.policy_optimizer import PolicyOptimizer, frozen
from modbot.train.config import TrainConfig
from modbot.train.trainer import Trainer


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir")
    parser.add_argument("--std", type=float, nargs="+", default=[0.02, 0.05, 0.1, 0.2, 0.3])
    parser.add_argument("--draws", type=int, default=8, help="noise draws per std")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()

    with open(f"{args.run_dir}/config.yaml") as f:
        config = TrainConfig.model_validate({**yaml.safe_load(f), "torch_threads": 1})
    trainer = Trainer(config, args.run_dir, resume=True, progress=False)
    heightmaps = [g.sample for g in trainer._grids]
    opt = PolicyOptimizer(trainer.policy, trainer.model, trainer.policy_start_states(), heightmaps,
                          config.policy_opt, config.reward, noise=config.policy_opt.obs_noise)
    policy = trainer.policy
    bounds = policy._log_std_bounds
    # the noisy rollouts run in training mode, as in policy optimisation, where batch norm updates its running
    # statistics; the mean-action figure below is the policy's as saved
    saved = copy.deepcopy(policy.state_dict())
    results = []
    for std in args.std:
        policy._log_std_bounds = (math.log(std), math.log(std))
        returns = []
        with torch.no_grad(), frozen(opt.model):
            for _ in range(args.draws):
                res = opt._rollout(opt.val_graph, opt.val_buffers, deterministic=False, noise=opt.noise)
                returns.append(float(opt.val_graph.design_mean(res.returns()).mean()))
        mean = sum(returns) / len(returns)
        results.append({"std": std, "reward": mean, "spread": max(returns) - min(returns)})
        print(f"std {std:.3f}: imagined reward {mean:.4f} (draws spread {max(returns) - min(returns):.4f})")
    policy._log_std_bounds = bounds
    policy.load_state_dict(saved)
    learned = opt.validate()  # the mean action, no noise, from the same start states
    print(f"deterministic (mean action): {learned:.4f}")
    for a, b in zip(results, results[1:]):
        slope = -(b["reward"] - a["reward"]) / (math.log(b["std"]) - math.log(a["std"]))
        print(f"std {a['std']:.3f} -> {b['std']:.3f}: -dR/dlog(std) = {slope:.4f} (entropy weight that keeps it here)")
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"run": args.run_dir, "iteration": trainer.iteration, "horizon": config.policy_opt.horizon,
                       "deterministic": learned, "by_std": results}, f, indent=2)


if __name__ == "__main__":
    main()
