"""Model-free refinement of a policy on one design: evolution strategies on the simulator's own distance.

The learned model predicts almost none of the height a climbing gait gains at a riser (docs/broad-training.md,
"What limits the learner"), so a policy optimised through it never learns to climb. This refines the policy's
weights against the simulator instead: each iteration draws ``--pairs`` noise directions, runs the policy with the
weights moved by +sigma and -sigma along each on the same terrain draws and starts (``--episodes`` at the target
height, ``--guard-episodes`` at the guard height), ranks the members by their mean distance and moves the weights
by Adam along the rank-weighted directions (antithetic OpenAI-style ES). Every ``--check-every`` iterations the
current weights run on a fixed set of selection draws; the best of those is written as the result.

    python results/finetune/es_refine.py CHECKPOINT DESIGN --out runs/es-DESIGN [--budget-s 1200]

Terrain draws come from the training block (members) and the selection block (checks) of
``modbot.terrain.draws``, never the evaluation block ``modbot eval --terrain-draw episode`` uses.
"""

from __future__ import annotations

import argparse
import csv
import multiprocessing as mp
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import torch
from torch.nn.utils import vector_to_parameters

from modbot.control.learned import LearnedController
from modbot.design.design import Design
from modbot.learn.policy_file import atomic_save, build_policy, load_policy_file
from modbot.sim.config import SimConfig
from modbot.sim.rollout import run_episodes
from modbot.sim.simulator import Simulator
from modbot.terrain import make_terrain
from modbot.terrain.draws import draw_seed

_WORKER: dict = {}


def _init_worker(checkpoint: str, design: str) -> None:
    torch.set_num_threads(1)
    data = load_policy_file(Path(checkpoint))
    policy = build_policy(data["policy"], checkpoint)
    policy.eval()
    _WORKER.update(policy=policy, design=Design.from_string(design), sims={}, sim_config=SimConfig())


def _set_weights(policy: torch.nn.Module, flat: np.ndarray) -> None:
    dtype = next(policy.parameters()).dtype
    vector_to_parameters(torch.as_tensor(flat, dtype=dtype), policy.parameters())


def _episodes(flat: np.ndarray, episodes: list[tuple], steps: int) -> list[float]:
    """Distances of ``episodes`` ((terrain, height_cm, terrain_seed, start_seed) each) with weights ``flat``,
    side by side in this process."""
    w = _WORKER
    _set_weights(w["policy"], flat)
    keys = [(t, h, ts) for t, h, ts, _ in episodes]
    for key in [k for k in w["sims"] if k not in keys]:  # drop the worlds of earlier iterations' draws
        w["sims"].pop(key).close()
    sims = []
    for key in keys:
        if key not in w["sims"]:
            w["sims"][key] = Simulator(w["design"], make_terrain(key[0], key[1], key[2]), w["sim_config"])
        sims.append(w["sims"][key])
    controller = LearnedController(w["policy"], w["design"], "es", batch=len(sims))
    runs = run_episodes(sims, controller, steps, [s for *_, s in episodes])
    return [r.distance for r in runs]


def centered_ranks(x: np.ndarray) -> np.ndarray:
    """Ranks scaled to [-0.5, 0.5]: the update depends on the order of the members, not on outlying distances."""
    ranks = np.empty(len(x))
    ranks[np.argsort(x)] = np.arange(len(x))
    return ranks / (len(x) - 1) - 0.5


def es_gradient(fitness: np.ndarray, noise: np.ndarray, sigma: float) -> np.ndarray:
    """The ascent direction from antithetic members: ``fitness[2i]`` and ``fitness[2i + 1]`` were measured at
    +sigma and -sigma along ``noise[i]``; their centered ranks' difference weights that direction."""
    r = centered_ranks(np.asarray(fitness, dtype=float)).reshape(len(noise), 2)
    return ((r[:, 0] - r[:, 1])[:, None] * noise).sum(0) / (2 * len(noise) * sigma)


def adam_ascent(adam: torch.optim.Adam, moved: torch.Tensor, grad: np.ndarray) -> np.ndarray:
    """One step of ``adam`` (over the single tensor ``moved``) up ``grad``; torch's Adam descends, so it is given the
    negative. Returns ``moved`` after the step, as an array that shares its memory."""
    moved.grad = torch.from_numpy(-grad)
    adam.step()
    return moved.detach().numpy()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint")
    ap.add_argument("design")
    ap.add_argument("--out", required=True, help="directory for policy-best.pt, es.csv")
    ap.add_argument("--terrain", default="stairs")
    ap.add_argument("--height-cm", type=float, default=10.0)
    ap.add_argument("--guard-height-cm", type=float, default=2.0)
    ap.add_argument("--episodes", type=int, default=3, help="episodes per member at the target height")
    ap.add_argument("--guard-episodes", type=int, default=1, help="episodes per member at the guard height")
    ap.add_argument("--guard-weight", type=float, default=0.5)
    ap.add_argument("--pairs", type=int, default=8)
    ap.add_argument("--sigma", type=float, default=0.02, help="noise scale, relative to each tensor's rms")
    ap.add_argument("--lr", type=float, default=0.01, help="Adam step, relative to each tensor's rms")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--check-every", type=int, default=5)
    ap.add_argument("--check-episodes", type=int, default=8)
    ap.add_argument("--budget-s", type=float, default=1200.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    data = load_policy_file(Path(args.checkpoint))
    policy = build_policy(data["policy"], args.checkpoint)
    params = [p.detach().double().numpy().ravel() for p in policy.parameters()]
    theta = np.concatenate(params)
    # Noise and steps per tensor in units of its own rms: a bias near zero and a weight matrix move alike.
    scale = np.concatenate([np.full(p.size, max(float(np.sqrt(np.mean(p * p))), 1e-2)) for p in params])
    # Adam on the move from the start, in those units: theta = start + scale * moved.
    start_theta = theta.copy()
    moved = torch.zeros(theta.size, dtype=torch.float64, requires_grad=True)
    adam = torch.optim.Adam([moved], lr=args.lr)
    rng = np.random.default_rng(args.seed)

    check_set = ([(args.terrain, args.height_cm, draw_seed("select", args.seed, k), 900_000 + k)
                  for k in range(args.check_episodes)]
                 + [(args.terrain, args.guard_height_cm, draw_seed("select", args.seed, 1000 + k), 910_000 + k)
                    for k in range(max(1, args.check_episodes // 4))])
    n_target = args.check_episodes

    def fitness(d: list[float], n: int) -> float:
        return float(np.mean(d[:n]) + args.guard_weight * np.mean(d[n:])) if len(d) > n else float(np.mean(d))

    ctx = mp.get_context("spawn")
    pool = ProcessPoolExecutor(args.workers, mp_context=ctx, initializer=_init_worker,
                               initargs=(args.checkpoint, args.design))
    log = open(out / "es.csv", "w", newline="")
    writer = csv.writer(log)
    writer.writerow(["iteration", "elapsed_s", "members_mean", "members_best", "check_target_m", "check_guard_m",
                     "check_fitness"])

    def check(flat: np.ndarray) -> tuple[float, float, float]:
        half = len(check_set) // 2
        parts = [pool.submit(_episodes, flat, check_set[:half], args.steps),
                 pool.submit(_episodes, flat, check_set[half:], args.steps)]
        d = parts[0].result() + parts[1].result()
        return float(np.mean(d[:n_target])), float(np.mean(d[n_target:])), fitness(d, n_target)

    start = time.time()
    best = check(theta)
    best_theta, best_iter = theta.copy(), 0
    writer.writerow([0, round(time.time() - start, 1), "", "", *[round(x, 4) for x in best]])
    log.flush()
    print(f"start: check {best[0]:.2f} m at {args.height_cm:g} cm, {best[1]:.2f} m at {args.guard_height_cm:g} cm",
          flush=True)
    iteration = 0
    while time.time() - start < args.budget_s:
        iteration += 1
        episodes = ([(args.terrain, args.height_cm, draw_seed("train", args.seed, iteration * 64 + k),
                      iteration * 64 + k) for k in range(args.episodes)]
                    + [(args.terrain, args.guard_height_cm, draw_seed("train", args.seed, iteration * 64 + 32 + k),
                        iteration * 64 + 32 + k) for k in range(args.guard_episodes)])
        noise = rng.standard_normal((args.pairs, theta.size))
        members = [theta + sign * args.sigma * scale * eps for eps in noise for sign in (1, -1)]
        futures = [pool.submit(_episodes, m, episodes, args.steps) for m in members]
        f = np.array([fitness(fu.result(), args.episodes) for fu in futures])
        theta = start_theta + scale * adam_ascent(adam, moved, es_gradient(f, noise, args.sigma))
        line = [iteration, round(time.time() - start, 1), round(float(f.mean()), 4), round(float(f.max()), 4)]
        if iteration % args.check_every == 0:
            c = check(theta)
            if c[2] > best[2]:
                best, best_theta, best_iter = c, theta.copy(), iteration
            line += [round(x, 4) for x in c]
            elapsed = time.time() - start
            print(f"iteration {iteration}: members {f.mean():.2f} m; check {c[0]:.2f} / {c[1]:.2f} m "
                  f"(best {best[0]:.2f} at {best_iter}); {elapsed:.0f} s, "
                  f"{max(0.0, args.budget_s - elapsed):.0f} s left", flush=True)
        writer.writerow(line)
        log.flush()
    pool.shutdown()
    log.close()
    _set_weights(policy, best_theta)
    data["policy"] = policy.to_checkpoint()
    data["config"] = {**data["config"], "es_refine": {**vars(args), "best_iteration": best_iter,
                                                      "iterations": iteration}}
    atomic_save(data, out / "policy-best.pt")
    print(f"wrote {out / 'policy-best.pt'}: iteration {best_iter} of {iteration}, check {best[0]:.2f} m at "
          f"{args.height_cm:g} cm, {best[1]:.2f} m at {args.guard_height_cm:g} cm; {time.time() - start:.0f} s",
          flush=True)


if __name__ == "__main__":
    os.environ.setdefault("PYTHONWARNINGS", "ignore")
    main()
