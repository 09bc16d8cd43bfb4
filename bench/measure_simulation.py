"""Simulator figures that the actuator model and the physics step change: run before and after such a change.

    python bench/measure_simulation.py --out bench/results/simulation-NAME.json [--substeps N]

It measures, with the hand-made baseline (``tripod``) and the shipped policy:

- the hexapod's flat-ground speed: mean forward speed (distance / episode time) over perturbed episodes, and the
  fastest single episode;
- wheel slip on flat ground for the shipped wheeled designs. The slip of a wheel in contact with the ground is the
  horizontal speed of its tyre's lowest point (0 when the wheel rolls without slipping); the slip ratio is the sum
  of those speeds over the sum of the rim speeds |omega| * r, over every control step at which the wheel touches
  the ground and turns (rim speed above 2 cm/s). 0 means pure rolling, 1 a wheel spinning on the spot or dragged;
- foot penetration: how deep the feet's spheres sink into the ground on flat terrain and on 10 cm stairs (p95 and
  max of the deepest contact per control step, mm);
- contact stability on 10 cm stairs and curbs: the body's vertical jitter (std of the vertical acceleration, m/s^2,
  from the control-rate z velocity) and the share of episodes that flip.

Only public simulator calls that every version of ``modbot.sim.simulator`` offers are used, so one script measures
both sides of a change.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import pybullet as pb

from modbot.control.registry import make_controller
from modbot.design.catalog import CATALOG
from modbot.design.design import Design
from modbot.sim.config import SimConfig
from modbot.sim.simulator import Simulator
from modbot.terrain import make_terrain

POLICY = "results/old-simulator/modbot-paper.pt"
WHEELED = ("wllllw", "lwllwl", "llwwll", "wlllwl", "lwlwll", "llwllw")


def _episodes(design: str, terrain: str, height: float, controller: str, episodes: int, steps: int,
              config: SimConfig, per_step):
    """Run ``episodes`` perturbed episodes, calling ``per_step(sim, state)`` after each control step; returns the
    per-episode (distance, flipped) and the wall time spent stepping."""
    d = Design.from_string(design)
    out, wall = [], 0.0
    with Simulator(d, make_terrain(terrain, height), config) as sim:
        ctl = make_controller(controller, d, config.control_dt, terrain=sim.terrain, steps=steps)
        for k in range(episodes):
            state = sim.reset(seed=k)
            ctl.reset(k)
            start, flipped = state[0], False
            for _ in range(steps):
                t0 = time.perf_counter()
                state = sim.step(ctl.act(state, sim.heightmap(state)))
                wall += time.perf_counter() - t0
                per_step(sim, state)
                if sim.flipped(state):
                    flipped = True
                    break
            out.append((float(state[0] - start), flipped))
    return out, wall


def hexapod_speed(controller: str, episodes: int, steps: int, config: SimConfig) -> dict:
    runs, _ = _episodes("llllll", "flat", 0.0, controller, episodes, steps, config, lambda sim, s: None)
    duration = steps * config.control_dt
    speeds = [dist / duration for dist, _ in runs]
    return {"controller": controller, "episodes": episodes, "steps": steps,
            "mean_speed_m_s": round(float(np.mean(speeds)), 4), "fastest_episode_m_s": round(max(speeds), 4),
            "flipped": sum(f for _, f in runs)}


def wheel_slip(controller: str, episodes: int, steps: int, config: SimConfig) -> dict:
    slip_sum = rim_sum = 0.0
    counted = 0
    body_speeds = []

    def record(sim, state):
        nonlocal slip_sum, rim_sum, counted
        tyres = sim.tyre_velocities()
        omegas = [s[1] for s in pb.getJointStates(sim.robot, sim.drive_joints, physicsClientId=sim.client)]
        for link, v, omega in zip(sim.drive_joints, tyres, omegas):
            rim = abs(omega) * CATALOG.wheel.radius
            touching = pb.getContactPoints(bodyA=sim.robot, linkIndexA=link, physicsClientId=sim.client)
            if touching and rim > 0.02:
                slip_sum += float(np.hypot(v[0], v[1]))
                rim_sum += rim
                counted += 1
        body_speeds.append(float(np.hypot(state[6], state[7])))

    per_design = {}
    for design in WHEELED:
        before = (slip_sum, rim_sum, counted)
        _episodes(design, "flat", 0.0, controller, episodes, steps, config, record)
        ds, dr, dc = slip_sum - before[0], rim_sum - before[1], counted - before[2]
        per_design[design] = {"slip_ratio": round(ds / dr, 4) if dr else None,
                              "mean_slip_m_s": round(ds / dc, 4) if dc else None,
                              "mean_rim_speed_m_s": round(dr / dc, 4) if dc else None}
    return {"controller": controller, "episodes_per_design": episodes, "steps": steps,
            "slip_ratio": round(slip_sum / rim_sum, 4) if rim_sum else None,
            "mean_slip_m_s": round(slip_sum / counted, 4) if counted else None,
            "mean_rim_speed_m_s": round(rim_sum / counted, 4) if counted else None,
            "mean_body_speed_m_s": round(float(np.mean(body_speeds)), 4), "designs": per_design}


def contact_figures(terrain: str, height: float, episodes: int, steps: int, config: SimConfig,
                    design: str = "llllll") -> dict:
    """Foot penetration and body jitter of the tripod on ``design`` (the hexapod: legs only, so every contact is a
    foot's; on a design with wheels the deepest contact may be a tyre's)."""
    depths, accels, flips = [], [], 0
    last_vz = [None]

    def record(sim, state):
        contacts = pb.getContactPoints(bodyA=sim.robot, physicsClientId=sim.client)
        depths.append(max([-c[8] for c in contacts], default=0.0))
        if last_vz[0] is not None:
            accels.append((state[8] - last_vz[0]) / config.control_dt)
        last_vz[0] = state[8]

    runs, wall = _episodes(design, terrain, height, "tripod", episodes, steps, config, record)
    flips = sum(f for _, f in runs)
    d = np.array(depths) * 1000
    return {"design": design, "terrain": terrain, "height_cm": height, "episodes": episodes, "steps": steps,
            "penetration_p95_mm": round(float(np.percentile(d, 95)), 3), "penetration_max_mm": round(float(d.max()), 3),
            "vertical_accel_std_m_s2": round(float(np.std(accels)), 3), "flipped": flips,
            "mean_distance_m": round(float(np.mean([r for r, _ in runs])), 3),
            "env_steps_per_s": round(len(depths) / wall, 1)}


def baseline_table(episodes: int, steps: int, config: SimConfig, workers: int) -> list[dict]:
    """``modbot eval --controller tripod --design train --design test --terrain flat --terrain stairs --terrain
    curbs --height-cm 2 --height-cm 10`` (same seeds), at this script's physics step."""
    from modbot.design.library import resolve_all
    from modbot.control.parallel import EpisodeJob, run_jobs

    designs = [d.to_string() for d in resolve_all(["train", "test"])]
    cells = [(d, t, h) for h in (2.0, 10.0) for t in ("flat", "stairs", "curbs") for d in designs]
    jobs = [EpisodeJob(design=d, terrain=t, height_cm=h, controller="tripod", seed=k, steps=steps, sim=config)
            for d, t, h in cells for k in range(episodes)]
    t0 = time.perf_counter()
    runs = run_jobs(jobs, workers=workers, progress=False)
    wall = time.perf_counter() - t0
    rows = []
    for i, (d, t, h) in enumerate(cells):
        dist = [r.distance for r in runs[i * episodes:(i + 1) * episodes]]
        rows.append({"design": d, "terrain": t, "height_cm": h, "mean": round(float(np.mean(dist)), 4),
                     "std": round(float(np.std(dist)), 4),
                     "flipped": sum(r.flipped for r in runs[i * episodes:(i + 1) * episodes])})
    steps_run = sum(len(r.actions) for r in runs)
    return {"rows": rows, "mean_distance_m": round(float(np.mean([r["mean"] for r in rows])), 4),
            "wall_s": round(wall, 1), "control_steps_per_s": round(steps_run / wall, 1), "workers": workers}


def step_throughput(substeps: list[int], rounds: int = 3, steps: int = 200) -> dict:
    """Control steps per second of one process at each physics step, in alternating rounds (so that a change in the
    machine's load hits every setting alike): the tripod on the hexapod on flat ground and on lwllwl on 10 cm stairs,
    ``sim.step`` alone timed."""
    cases = (("llllll", "flat", 0.0), ("lwllwl", "stairs", 10.0))
    walls = {n: {c: 0.0 for c in cases} for n in substeps}
    for _ in range(rounds):
        for n in substeps:
            for case in cases:
                _, wall = _episodes(*case, "tripod", 1, steps, SimConfig(substeps=n), lambda sim, st: None)
                walls[n][case] += wall
    out = {"rounds": rounds, "steps": steps, "cases": {}}
    for case in cases:
        name = f"{case[0]} {case[1]}" + (f" {case[2]:g} cm" if case[2] else "")
        out["cases"][name] = {f"substeps_{n}": round(rounds * steps / walls[n][case], 1) for n in substeps}
        out["cases"][name]["ratio"] = round(walls[substeps[0]][case] / walls[substeps[-1]][case], 3)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--substeps", type=int, default=None, help="physics sub-steps per control step")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--skip-policy", action="store_true")
    parser.add_argument("--table", action="store_true", help="also the tripod's baseline table at this step")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--contact-design", default="llllll", help="design of the contact figures (default: the "
                                                                       "hexapod)")
    parser.add_argument("--throughput", default=None, metavar="N,M",
                        help="only the control steps/s of one process at these sub-step counts, alternating rounds")
    parser.add_argument("--parts", default="speed,slip,contact",
                        help="comma-separated figures to measure: speed, slip, contact, table (default: all but "
                             "table; --table adds it)")
    args = parser.parse_args()
    if args.throughput:
        result = step_throughput([int(n) for n in args.throughput.split(",")])
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
        print(json.dumps(result, indent=2))
        return
    parts = {p.strip() for p in args.parts.split(",") if p.strip()} | ({"table"} if args.table else set())
    unknown = parts - {"speed", "slip", "contact", "table"}
    if unknown:
        parser.exit(2, f"measure_simulation: unknown --parts {', '.join(sorted(unknown))}\n")
    config = SimConfig() if args.substeps is None else SimConfig(substeps=args.substeps)
    controllers = ["tripod"] + ([] if args.skip_policy else [POLICY])
    t0 = time.perf_counter()
    result = {"physics_dt": config.physics_dt, "substeps": config.substeps}
    if "speed" in parts:
        result["hexapod_flat_speed"] = [hexapod_speed(c, args.episodes, args.steps, config) for c in controllers]
    if "slip" in parts:
        result["wheel_slip_flat"] = [wheel_slip(c, max(2, args.episodes // 5), args.steps, config)
                                     for c in controllers]
    if "contact" in parts:
        result["contact"] = [contact_figures(t, h, max(2, args.episodes // 2), args.steps, config,
                                             args.contact_design)
                             for t, h in (("flat", 0.0), ("stairs", 10.0), ("curbs", 10.0))]
    if "table" in parts:
        result["baseline_table"] = baseline_table(args.episodes, args.steps, config, args.workers)
    result["wall_s"] = round(time.perf_counter() - t0, 1)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
