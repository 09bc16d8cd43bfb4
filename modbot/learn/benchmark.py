"""Time the learning pieces on this machine: ``python -m modbot.learn.benchmark [--threads 2] [--hidden 128]``.

Measures (random networks, flat sloped stand-in terrain, no simulator):
- one policy-optimisation step (T-step rollout through model + policy, backward, Adam) at a batch size;
- one model minibatch (one-step loss and H-step loss);
- policy inference for one robot (``PolicyController`` fast and plain paths, and the bare ``policy.act``).
``modbot bench learn`` (``modbot/bench/learn.py``) gives the issue's figures as JSON.
Numbers depend on what else runs on the machine: check ``uptime`` first.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import torch

from modbot.learn.controller import PolicyController
from modbot.learn.data import TrajectoryData
from modbot.learn.dynamics import DynamicsConfig, ModularDynamics
from modbot.learn.graph import compile_batch, compile_design
from modbot.learn.model_training import ModelTrainConfig, ModelTrainer, _Windows
from modbot.learn.networks import GNNConfig
from modbot.learn.policy import ModularPolicy, PolicyConfig, observe
from modbot.learn.policy_optimizer import PolicyOptConfig, PolicyOptimizer, StartStates

GRID = torch.linspace(-0.75, 0.75, 21)


def sloped(x, y, yaw, z):
    gx = GRID[None, :, None] * torch.cos(yaw)[:, None, None] + x[:, None, None]
    return (0.05 * gx).expand(-1, 21, 21) - z[:, None, None]


def standing(ports: str, n: int) -> torch.Tensor:
    g = compile_design(ports)
    s = torch.zeros(n, g.state_dim)
    s[:, 2] = 0.2
    legs = g.state_index["leg"]
    s[:, legs[:, 0]] = math.pi / 2
    s[:, legs[:, 2]] = math.pi / 2
    return s + 0.01 * torch.randn_like(s)


def _time(fn, repeats: int) -> list[float]:
    fn()
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return out


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--hidden", type=int, default=128)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--horizon", type=int, default=20)
    p.add_argument("--designs", default="llllll", help="comma-separated port strings")
    p.add_argument("--detach-pose", action="store_true", help="no gradient through the heightmap lookup pose")
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    designs = args.designs.split(",")
    gnn = GNNConfig(hidden=args.hidden)
    model = ModularDynamics(DynamicsConfig(gnn=gnn.model_copy(update={"update": "mlp"})))
    policy = ModularPolicy(PolicyConfig(gnn=gnn.model_copy(update={"update": "gru"})))
    print(f"threads {args.threads}, hidden {args.hidden}, designs {designs}, load {os.getloadavg()[0]:.2f}")

    starts = [StartStates(d, standing(d, 64)) for d in designs]
    cfg = PolicyOptConfig(batch_size=args.batch, horizon=args.horizon, validate_every=10 ** 9,
                          detach_heightmap_pose=args.detach_pose)
    opt = PolicyOptimizer(policy, model, starts, sloped, cfg)
    opt.step()
    ts = _time(opt.step, args.repeats)
    print(f"policy-optimisation step, batch {args.batch}, T {args.horizon}: "
          f"median {sorted(ts)[len(ts) // 2]:.3f} s  ({', '.join(f'{t:.3f}' for t in ts)})")

    n, steps = 32, 20
    data = [TrajectoryData(d, standing(d, n * (steps + 1)).reshape(n, steps + 1, -1),
                           torch.rand(n, steps, compile_design(d).action_dim) * 2 - 1,
                           torch.full((n, steps + 1, 21, 21), -0.2)) for d in designs]
    for H in (1, 10):
        trainer = ModelTrainer(model, ModelTrainConfig(batch_size=512, multistep_horizon=H))
        windows = [_Windows([x], H) for x in data]
        b = 512 // len(designs)
        strings = [d for d in designs]

        def minibatch() -> None:
            rows = [torch.randint(len(w), (b,)) for w in windows]
            loss = trainer.window_loss(strings, [w.gather(r) for w, r in zip(windows, rows)])
            trainer.optimizer.zero_grad()
            loss.backward()
            trainer.optimizer.step()

        model.train()
        ts = _time(minibatch, args.repeats)
        print(f"model minibatch, batch 512, {H}-step loss: median {sorted(ts)[len(ts) // 2] * 1e3:.1f} ms")

    torch.set_num_threads(1)
    policy.eval()
    for d in designs:
        ctrl, plain = PolicyController(policy, d), PolicyController(policy, d, fast=False)
        s, hm = standing(d, 1)[0], torch.full((21, 21), -0.2)
        ts = _time(lambda: [ctrl(s, hm) for _ in range(100)], 3)
        tp = _time(lambda: [plain(s, hm) for _ in range(100)], 3)
        g = compile_batch([d], 1)
        obs = observe(g, g.pack_state([s[None]]), hm[None])
        h = policy.initial_hidden(None, g)
        with torch.no_grad():
            ta = _time(lambda: [policy.act(obs, h, True) for _ in range(100)], 3)
        print(f"inference {d}, batch 1, 1 thread: controller {min(ts) * 10:.2f} ms (fast path), "
              f"{min(tp) * 10:.2f} ms (plain), policy.act {min(ta) * 10:.2f} ms")


if __name__ == "__main__":
    main()
