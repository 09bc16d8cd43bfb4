"""Simulation throughput: control steps per second, the environment's overhead over bare physics, and scaling
across worker processes.

Overhead is measured on the same robot in the same world replaying the same actions: the environment's step
(velocity-limit clipping, motor commands, joint and torque read-out, state, heightmap) against a raw
PyBullet loop that only sets the motor targets and calls ``stepSimulation``. A reset rebuilds a stepped world, so
its cost is reported too, as milliseconds and as a share of a 200-step episode.
"""

from __future__ import annotations

import multiprocessing as mp
import time

from modbot.bullet import pybullet
from modbot.control.tripod import TripodController
from modbot.design.design import Design
from modbot.sim.simulator import Simulator
from modbot.terrain import make_terrain
from modbot.train.environment import bench_machine

CASES = [("llllll", "flat", 0.0), ("llllll", "stairs", 10.0), ("lwllwl", "flat", 0.0), ("lwllwl", "stairs", 10.0)]
STEPS = 400
pb = pybullet()
EPISODE_STEPS = 200  # the evaluation protocol's episode, for the reset's share of an episode


def _env_rate(design: str, terrain: str, height: float, steps: int, rounds: int = 4, resets: int = 5) -> dict:
    """Environment steps and bare physics steps, timed in alternating rounds so load changes hit both alike, and
    the seconds per reset of a stepped world."""
    d = Design.from_string(design)
    with Simulator(d, make_terrain(terrain, height)) as sim:
        controller = TripodController(d, sim.config.control_dt)
        state = sim.reset(seed=0)
        actions = []
        for _ in range(steps):  # record a realistic action sequence first, outside the timing
            actions.append(controller.act(state, None))
            state = sim.step(actions[-1])
        env_time = bare_time = 0.0
        per_round = steps // rounds
        forces = list(sim.max_torque)
        for r in range(rounds):
            chunk = actions[r * per_round:(r + 1) * per_round]
            sim.reset(seed=0)
            t0 = time.perf_counter()
            for a in chunk:
                state = sim.step(a)
                sim.heightmap(state)
            env_time += time.perf_counter() - t0
            # The least a raw PyBullet loop must do for the same actions: set the motors, step the physics.
            sim.reset(seed=0)
            t0 = time.perf_counter()
            for a in chunk:
                pb.setJointMotorControlArray(sim.robot, sim.joints, pb.VELOCITY_CONTROL,
                                             targetVelocities=list(a * sim.max_speed), forces=forces,
                                             physicsClientId=sim.client)
                for _ in range(sim.config.substeps):
                    pb.stepSimulation(physicsClientId=sim.client)
            bare_time += time.perf_counter() - t0
        # A reset after a step builds the world anew (so no episode depends on the ones before it): its price.
        reset_time = 0.0
        for _ in range(resets):
            sim.step(actions[0])
            t0 = time.perf_counter()
            sim.reset(seed=0)
            reset_time += time.perf_counter() - t0
    n = per_round * rounds
    return {"steps_per_s": n / env_time, "bare_steps_per_s": n / bare_time, "overhead": env_time / bare_time - 1.0,
            "reset_s": reset_time / resets}


def _worker(args) -> None:
    import torch

    torch.set_num_threads(1)
    _env_rate(*args)


def benchmark_sim(steps: int = STEPS) -> dict:
    machine = bench_machine()
    cores = machine["cores"]
    rows = []
    for design, terrain, height in CASES:
        t0 = time.perf_counter()
        single = _env_rate(design, terrain, height, steps)
        single_wall = time.perf_counter() - t0
        ctx = mp.get_context("spawn")
        with ctx.Pool(cores) as pool:
            pool.map(_worker, [(design, "flat", 0.0, 8)] * cores)  # warm the workers' imports
            t0 = time.perf_counter()
            pool.map(_worker, [(design, terrain, height, steps)] * cores)
            wall = time.perf_counter() - t0
        # The same whole job, once per process: the speed-up is work done per wall second against one process.
        parallel_speedup = cores * single_wall / wall
        rows.append({"design": design, "terrain": terrain, "height_cm": height,
                     "control_steps_per_s": round(single["steps_per_s"], 1),
                     "bare_physics_control_steps_per_s": round(single["bare_steps_per_s"], 1),
                     "env_overhead_ratio": round(single["overhead"], 4),
                     "reset_ms": round(1000 * single["reset_s"], 1),
                     "reset_share_of_episode": round(single["reset_s"] / (single["reset_s"] + EPISODE_STEPS
                                                                          / single["steps_per_s"]), 4),
                     "parallel_processes": cores,
                     "parallel_control_steps_per_s": round(single["steps_per_s"] * parallel_speedup, 1),
                     "parallel_speedup": round(parallel_speedup, 3)})
        print(f"{design} {terrain:<7} {height:>4g}cm  {rows[-1]['control_steps_per_s']:>7.1f} steps/s  "
              f"overhead {100 * single['overhead']:5.1f}%  reset {1000 * single['reset_s']:5.1f} ms  "
              f"x{parallel_speedup:.2f} on {cores} processes")
    return {"benchmark": "sim", "machine": machine, "steps_per_case": steps, "cases": rows,
            "goal": {"env_overhead_ratio_below": 0.15, "parallel_speedup_near": cores,
                     "reset_share_of_episode_below": 0.1}}
