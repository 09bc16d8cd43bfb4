"""Collection at bench speed: the training data phase's path against a raw PyBullet loop, in the same run.

The collection path is what a training iteration runs for its on-policy data: ``EpisodeJob``s through a
``WorkerPool`` (spawned worker processes, one simulator per design and terrain kept in each, the controller
rebuilt when the checkpoint file changes, the trajectory with its heightmaps sent back), with the paper preset's
mix of controllers: the policy's own episodes and its plan through the model with correlated noise
(``planned:0.3:...``), 100 control steps each, four of each per design × terrain (so they run side by side in
batches of four, as a training iteration's do), on the training designs and terrains. The checkpoint is a fresh copy
each round, as after a training iteration, so every worker loads it again.

The raw loop is the physics alone in as many worker processes: the same robot in the same world, reset by
``restoreState`` and put at the collected episode's start pose and joint angles, replaying the same actions with
one ``setJointMotorControlArray`` per control step (peak torque, no torque-speed line) and the sub-steps'
``stepSimulation`` calls. Nothing else: no state, no
heightmap, no controller, no result sent back beyond a count.

The actuated loop is the physics the simulator is specified to do, and nothing around it: the raw loop plus the
settling at reset (``SimConfig.settle_time`` of sub-steps) and the actuators' torque–speed line at every sub-step
(a joint read, ``catalog.motor_command`` and a ``setJointMotorControlArray`` each, as ``Simulator.step`` does).
``ceiling`` = raw loop s ÷ actuated loop s: the highest ``ratio`` the collection path could reach if everything
but that physics (readings, heightmaps, controllers, the trajectory sent back) cost nothing; ``line_ceiling`` the
same without the settling, the torque–speed line's cost alone.

``ratio`` = collection control steps/s ÷ raw loop control steps/s, from alternating rounds of both, so that a
change in the machine's load hits both alike. The same ratio with the tripod controller separates the cost of
the learned controllers' inference from the machinery's.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from modbot import files
from modbot.design.design import Design
from modbot.paths import checkpoints_dir
from modbot.sim.config import SimConfig
from modbot.control.parallel import EpisodeJob, WorkerPool, _init_worker
from modbot.train.environment import bench_machine

DESIGNS = ("wllllw", "lwllwl", "llwwll")  # the paper preset's training designs
TERRAINS = (("stairs", 10.0), ("curbs", 10.0))
STEPS = 100  # the paper preset's data.policy_steps
ACTION_NOISE = 0.3  # the paper preset's data.action_noise
EPISODES = 4  # the paper preset's data.policy_episodes and data.noisy_episodes per design × terrain

_RAW_WORLDS: dict = {}


def _raw_world(design: str, terrain: str, height_cm: float, sim: SimConfig):
    """A bare PyBullet world with the robot, built once per worker process: (client, robot, joints, saved state,
    max speeds, peak torques, the actuators' no-load speeds)."""
    key = (design, terrain, height_cm, sim.model_dump_json())
    if key not in _RAW_WORLDS:
        from modbot.bullet import pybullet
        from modbot.design.catalog import CATALOG
        from modbot.design.urdf import actuated_joint_names
        from modbot.sim.simulator import urdf_path
        from modbot.sim.pybullet_terrain import build_terrain
        from modbot.terrain import make_terrain

        pb = pybullet()
        d = Design.from_string(design)
        c = pb.connect(pb.DIRECT)
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.setPhysicsEngineParameter(fixedTimeStep=sim.physics_dt, numSolverIterations=sim.solver_iterations,
                                     physicsClientId=c)
        build_terrain(c, make_terrain(terrain, height_cm), friction=CATALOG.ground_friction)
        robot = pb.loadURDF(str(urdf_path(d)), basePosition=(0, 0, 1), physicsClientId=c)
        index = {pb.getJointInfo(robot, j, physicsClientId=c)[1].decode(): j
                 for j in range(pb.getNumJoints(robot, physicsClientId=c))}
        joints = [index[n] for n in actuated_joint_names(d)]
        specs = [j for node in d.modules for j in CATALOG.module(node.type).joints]
        _RAW_WORLDS[key] = (c, robot, joints, pb.saveState(physicsClientId=c),
                            np.array([j.max_speed for j in specs]), [j.torque_limit for j in specs],
                            [j.actuator.max_speed for j in specs])
    return _RAW_WORLDS[key]


def start_joint_angles(design: str, state: np.ndarray) -> np.ndarray:
    """The actuated joints' angles in a design's state vector, in action order (a wheel's drive angle, which the
    state does not keep, as 0)."""
    from modbot.sim.layout import DesignLayout

    d = Design.from_string(design)
    angles = []
    for node, sl in zip(d.nodes, DesignLayout.of(d).state_slices):
        if node.type == "leg":
            angles += list(state[sl][:3])
        elif node.type == "wheel":
            angles += [state[sl][0], 0.0]
    return np.array(angles)


def raw_episode(design: str, terrain: str, height_cm: float, sim: SimConfig, start_pose: np.ndarray,
                actions: np.ndarray, joint_angles: np.ndarray | None = None) -> int:
    """Replay ``actions`` from ``start_pose`` (x, y, z, roll, pitch, yaw) and ``joint_angles`` (action order; default:
    the URDF's zero pose) in the bare world; returns the steps."""
    from modbot.bullet import pybullet

    pb = pybullet()
    c, robot, joints, saved, max_speed, forces, _ = _raw_world(design, terrain, height_cm, sim)
    _place(pb, c, robot, joints, saved, start_pose, joint_angles)
    for a in actions:
        pb.setJointMotorControlArray(robot, joints, pb.VELOCITY_CONTROL, targetVelocities=(a * max_speed).tolist(),
                                     forces=forces, physicsClientId=c)
        for _ in range(sim.substeps):
            pb.stepSimulation(physicsClientId=c)
    return len(actions)


def actuated_episode(design: str, terrain: str, height_cm: float, sim: SimConfig, start_pose: np.ndarray,
                     actions: np.ndarray, joint_angles: np.ndarray | None = None, settle: bool = True) -> int:
    """As :func:`raw_episode`, with the settling sub-steps first (unless not ``settle``) and the torque–speed line
    at every sub-step."""
    from modbot.bullet import pybullet
    from modbot.design.catalog import motor_command

    pb = pybullet()
    c, robot, joints, saved, max_speed, peak, no_load = _raw_world(design, terrain, height_cm, sim)
    _place(pb, c, robot, joints, saved, start_pose, joint_angles)

    def substep(command: list[float]) -> None:  # one physics step on the torque-speed line, as Simulator.step's
        speed = [s[1] for s in pb.getJointStates(robot, joints, physicsClientId=c)]
        target, force = motor_command(peak, no_load, speed, command)
        pb.setJointMotorControlArray(robot, joints, pb.VELOCITY_CONTROL, targetVelocities=target, forces=force,
                                     physicsClientId=c)
        pb.stepSimulation(physicsClientId=c)

    hold = [0.0] * len(joints)
    for _ in range(int(round(sim.settle_time / sim.physics_dt)) if settle else 0):
        substep(hold)
    for a in actions:
        command = (a * max_speed).tolist()
        for _ in range(sim.substeps):
            substep(command)
    return len(actions)


def _place(pb, c: int, robot: int, joints: list[int], saved: int, start_pose: np.ndarray,
           joint_angles: np.ndarray | None) -> None:
    """Restore the built world and put the robot at ``start_pose`` with ``joint_angles``."""
    pb.restoreState(saved, physicsClientId=c)
    pb.resetBasePositionAndOrientation(robot, start_pose[:3].tolist(),
                                       pb.getQuaternionFromEuler(start_pose[3:6].tolist()), physicsClientId=c)
    if joint_angles is not None:
        for j, q in zip(joints, joint_angles):
            pb.resetJointState(robot, j, float(q), 0.0, physicsClientId=c)


def _jobs(checkpoint: str, episodes: int, steps: int, controllers: list[str], seed0: int,
          cells: int | None = None, sim: SimConfig | None = None) -> list[EpisodeJob]:
    """``episodes`` of each controller on each design × terrain (the first ``cells`` of them, if given)."""
    jobs, seed = [], seed0
    for design, (terrain, height) in [(d, t) for d in DESIGNS for t in TERRAINS][:cells]:
        for controller in controllers:
            for _ in range(episodes):
                jobs.append(EpisodeJob(design=design, terrain=terrain, height_cm=height,
                                       controller=controller.format(ckpt=checkpoint), seed=seed, steps=steps,
                                       sim=sim or SimConfig()))
                seed += 1
    return jobs


# the replays of each round: (episode function, its keyword arguments)
LOOPS = {"raw": (raw_episode, {}), "actuated": (actuated_episode, {}), "line": (actuated_episode, {"settle": False})}


def _round(pool: WorkerPool, raw: ProcessPoolExecutor, jobs: list[EpisodeJob]) -> tuple[float, dict[str, float], int]:
    """One collection batch, then the replays (``LOOPS``) on the same episodes: (collection s, seconds per replay,
    control steps)."""
    t0 = time.perf_counter()
    runs = pool.run(jobs, progress=False)
    collect_s = time.perf_counter() - t0
    steps = sum(r.steps for r in runs)
    seconds = {}
    for name, (episode, options) in LOOPS.items():
        t0 = time.perf_counter()
        futures = [raw.submit(episode, j.design, j.terrain, j.height_cm, j.sim, r.states[0][:6], r.actions,
                              start_joint_angles(j.design, r.states[0]), **options) for j, r in zip(jobs, runs)]
        replayed = sum(f.result() for f in futures)
        seconds[name] = time.perf_counter() - t0
        assert replayed == steps
    return collect_s, seconds, steps


def benchmark_collect(quick: bool = False, workers: int | None = None, sim: SimConfig | None = None) -> dict:
    """``sim``: the simulator settings of both sides (default: ``SimConfig()``, what training uses)."""
    machine = bench_machine()
    sim = sim or SimConfig()
    workers = workers or int(machine["cores"])
    # quick: one round on two of the six design × terrain cells (one per worker)
    rounds, cells = (1, 2) if quick else (3, None)
    episodes = EPISODES
    mixes = {"training": ["{ckpt}", f"planned:{ACTION_NOISE}:{{ckpt}}"], "tripod": ["tripod"]}
    load_before = os.getloadavg()
    results = {}
    with tempfile.TemporaryDirectory(prefix="modbot-bench-collect-") as tmp, WorkerPool(workers) as pool, \
            ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_init_worker,
                                initargs=(os.getpid(),)) as raw:
        # warm both pools: worker start-up and the simulators' construction (one per episode of a batch) are paid
        # once per training run
        warm_checkpoint = Path(tmp) / "policy-warm.pt"
        files.copy_file(checkpoints_dir() / "modbot-paper.pt", warm_checkpoint)
        _round(pool, raw, _jobs(str(warm_checkpoint), episodes, 2, [c.format(ckpt=warm_checkpoint)
                                                                    for c in mixes["training"]], 10**6, cells, sim))
        for name, controllers in mixes.items():
            collect_s, steps = 0.0, 0
            replay_s = dict.fromkeys(LOOPS, 0.0)
            for r in range(rounds):
                checkpoint = Path(tmp) / f"policy-{name}-{r}.pt"  # a new file, as each iteration writes one
                files.copy_file(checkpoints_dir() / "modbot-paper.pt", checkpoint)
                c, seconds, n = _round(pool, raw, _jobs(str(checkpoint), episodes, STEPS, controllers, 1000 * r,
                                                         cells, sim))
                collect_s, steps = collect_s + c, steps + n
                replay_s = {k: replay_s[k] + seconds[k] for k in LOOPS}
            raw_s = replay_s["raw"]
            results[name] = {"controllers": [c.format(ckpt="CHECKPOINT") for c in controllers],
                             "control_steps": steps, "collect_steps_per_s": round(steps / collect_s, 1),
                             "raw_pybullet_steps_per_s": round(steps / raw_s, 1),
                             "actuated_steps_per_s": round(steps / replay_s["actuated"], 1),
                             "line_steps_per_s": round(steps / replay_s["line"], 1),
                             "ratio": round(raw_s / collect_s, 3), "ceiling": round(raw_s / replay_s["actuated"], 3),
                             "line_ceiling": round(raw_s / replay_s["line"], 3)}
            print(f"{name:<9} collection {steps / collect_s:7.1f} steps/s  raw PyBullet {steps / raw_s:7.1f} "
                  f"steps/s  ratio {raw_s / collect_s:.3f}  (ceiling {results[name]['ceiling']:.3f}, the line "
                  f"alone {results[name]['line_ceiling']:.3f}; {steps} control steps, {workers} processes)")
    return {"benchmark": "collect", "machine": machine, "quick": quick, "workers": workers,
            "physics_dt": sim.physics_dt, "substeps": sim.substeps,
            "designs": list(DESIGNS), "terrains": [f"{t} {h:g} cm" for t, h in TERRAINS], "episode_steps": STEPS,
            "rounds": rounds, "cells": len(DESIGNS) * len(TERRAINS) if cells is None else cells,
            "episodes_per_cell_and_controller": episodes,
            "load_average_before": [round(x, 2) for x in load_before],
            "load_average_after": [round(x, 2) for x in os.getloadavg()],
            "ratio": results["training"]["ratio"], "ceiling": results["training"]["ceiling"],
            "line_ceiling": results["training"]["line_ceiling"], **results,
            "goal": {"ratio_at_least": 0.85}}
