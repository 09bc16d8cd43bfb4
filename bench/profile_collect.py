"""Profile of the training data phase in one process: where a worker's episode time goes.

    python bench/profile_collect.py [--substeps N] [--lines 30]

Runs the paper preset's data-phase mix -- the shipped policy's own episodes and its plan through the model with
correlated noise (``planned:0.3:...``), four episodes of each on wllllw and lwllwl on 10 cm stairs, 100 steps each --
in the groups a training iteration's jobs run in (``group_jobs``, then ``run_batch``: the pool workers' function)
with warm simulators and controllers under cProfile, then the raw PyBullet loop of
``modbot bench collect`` on the same episodes, and prints both times, their ratio and the profile (cumulative, then
own time). Time it alone on the machine; a loaded machine changes the shares.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time

import torch

from modbot.bench.collect import raw_episode, start_joint_angles
from modbot.control.parallel import EpisodeJob, group_jobs, run_batch
from modbot.paths import checkpoints_dir
from modbot.sim.config import SimConfig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--substeps", type=int, default=None)
    parser.add_argument("--lines", type=int, default=30)
    args = parser.parse_args()
    torch.set_num_threads(1)
    sim = SimConfig() if args.substeps is None else SimConfig(substeps=args.substeps)
    ckpt = str(checkpoints_dir() / "modbot-paper.pt")
    cells = [(d, c) for d in ("wllllw", "lwllwl") for c in (ckpt, f"planned:0.3:{ckpt}")]
    jobs = [EpisodeJob(design=d, terrain="stairs", height_cm=10.0, controller=c, seed=4 * i + k, steps=100, sim=sim)
            for i, (d, c) in enumerate(cells) for k in range(4)]
    groups = group_jobs(jobs)

    def collect() -> list:
        runs = [None] * len(jobs)
        for g in groups:
            for i, run in zip(g, run_batch([jobs[i] for i in g])):
                runs[i] = run
        return runs

    collect()  # warm: simulators built, controllers loaded
    profile = cProfile.Profile()
    t0 = time.perf_counter()
    profile.enable()
    runs = collect()
    profile.disable()
    profiled = time.perf_counter() - t0
    t0 = time.perf_counter()
    for job, run in zip(jobs, runs):
        raw_episode(job.design, job.terrain, job.height_cm, job.sim, run.states[0][:6], run.actions,
                    start_joint_angles(job.design, run.states[0]))
    raw = time.perf_counter() - t0
    t0 = time.perf_counter()
    collect()
    plain = time.perf_counter() - t0
    print(f"collection {plain:.2f} s (profiled {profiled:.2f} s), raw PyBullet loop {raw:.2f} s, "
          f"ratio {raw / plain:.3f}; physics step {sim.physics_dt:.5f} s x {sim.substeps}")
    stats = pstats.Stats(profile)
    stats.sort_stats("cumulative").print_stats(args.lines)
    stats.sort_stats("tottime").print_stats(args.lines)


if __name__ == "__main__":
    main()
