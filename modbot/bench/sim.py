"""Simulation throughput: control steps per second, the environment's overhead over bare physics, and scaling
across worker processes.

Overhead is measured on the same robot in the same world: the environment's step (velocity-limit clipping, motor
commands, torque readings each sub-step, state read-out, heightmap) against the bare ``stepSimulation`` calls it
makes, with the motors left as they were.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time

import pybullet as pb

from modbot.control.tripod import TripodController
from modbot.design.design import Design
from modbot.sim.simulator import Simulator
from modbot.terrain import make_terrain

CASES = [("llllll", "flat", 0.0), ("llllll", "stairs", 10.0), ("lwllwl", "flat", 0.0), ("lwllwl", "stairs", 10.0)]
STEPS = 400


def _env_rate(design: str, terrain: str, height: float, steps: int) -> dict:
    d = Design.from_string(design)
    with Simulator(d, make_terrain(terrain, height)) as sim:
        controller = TripodController(d, sim.config.control_dt)
        state = sim.reset(seed=0)
        actions = []
        for _ in range(steps):  # record a realistic action sequence first, outside the timing
            actions.append(controller.act(state, None))
            state = sim.step(actions[-1])
        state = sim.reset(seed=0)
        t0 = time.perf_counter()
        for a in actions:
            state = sim.step(a)
            sim.heightmap(state)
        env_time = time.perf_counter() - t0
        sim.reset(seed=0)
        t0 = time.perf_counter()
        for _ in range(steps * sim.config.substeps):
            pb.stepSimulation(physicsClientId=sim.client)
        bare_time = time.perf_counter() - t0
    return {"steps_per_s": steps / env_time, "bare_steps_per_s": steps / bare_time,
            "overhead": env_time / bare_time - 1.0}


def _worker(args) -> float:
    import torch

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    _env_rate(*args)
    return time.perf_counter() - t0


def benchmark_sim(steps: int = STEPS) -> dict:
    cores = len(os.sched_getaffinity(0))
    rows = []
    for design, terrain, height in CASES:
        single = _env_rate(design, terrain, height, steps)
        ctx = mp.get_context("spawn")
        with ctx.Pool(cores) as pool:
            pool.map(_worker, [(design, "flat", 0.0, 10)] * cores)  # warm the workers' imports
            t0 = time.perf_counter()
            pool.map(_worker, [(design, terrain, height, steps)] * cores)
            wall = time.perf_counter() - t0
        # Each worker also runs the bare-physics pass; scale the total steps accordingly.
        per_job = steps / single["steps_per_s"] + steps / single["bare_steps_per_s"]
        parallel_speedup = cores * per_job / wall
        rows.append({"design": design, "terrain": terrain, "height_cm": height,
                     "control_steps_per_s": round(single["steps_per_s"], 1),
                     "bare_physics_control_steps_per_s": round(single["bare_steps_per_s"], 1),
                     "env_overhead_ratio": round(single["overhead"], 4),
                     "parallel_processes": cores,
                     "parallel_control_steps_per_s": round(single["steps_per_s"] * parallel_speedup, 1),
                     "parallel_speedup": round(parallel_speedup, 3)})
        print(f"{design} {terrain:<7} {height:>4g}cm  {rows[-1]['control_steps_per_s']:>7.1f} steps/s  "
              f"overhead {100 * single['overhead']:5.1f}%  x{parallel_speedup:.2f} on {cores} processes")
    return {"benchmark": "sim", "steps_per_case": steps, "cores": cores, "cases": rows,
            "goal": {"env_overhead_ratio_below": 0.15, "parallel_speedup_near": cores}}
