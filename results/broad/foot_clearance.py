"""How high each controller lifts its feet: the gap between each leg's lowest point and the ground under it.

    python results/broad/foot_clearance.py --sweep results/broad/sweeps/wide-vs-paper \
        --out results/broad/foot-clearance.json

Every control step of each episode, for every leg, the lowest point of its lower-leg link (shank and foot, from
PyBullet's bounding box) minus the terrain height under that box's centre; per episode the 95th and 99th
percentiles over steps and legs (a foot's swing apex shows in the top percentiles: about a third of the time a leg
is in the air), and the share of leg-steps more than 10 cm up, the riser height of Table 1's 10 cm stairs. Flat
ground and 10 cm stairs (the fixed instance of seed 0), the paper's training designs and one held-out design,
three perturbed starts of 200 steps each. ``--sweep`` measures the tripod and the selected policy of every finished
trial of a sweep; a controller given by itself is ``NAME=SPEC`` (any ``--controller`` of ``modbot eval``) or a bare
spec named after itself.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from modbot import files
from modbot.control.registry import make_controller
from modbot.design.design import Design
from modbot.sim.simulator import Simulator, pb
from modbot.terrain import make_terrain

DESIGNS = ("wllllw", "lwllwl", "llwwll", "wlllwl")
TERRAINS = (("flat", 0.0), ("stairs", 10.0))
SEEDS = (0, 1, 2)
STEPS = 200
RISER_M = 0.10


def episode_clearances(sim: Simulator, controller, seed: int, steps: int) -> tuple[np.ndarray, float]:
    """(steps, legs) gaps in metres between each leg's lowest point and the ground under it, and the distance."""
    knees = [j for j, n in zip(sim.joints, sim.joint_names) if n.endswith("_knee")]
    state = sim.reset(seed=seed)
    start_x = state[0]
    controller.reset(seed)
    rows = []
    for _ in range(steps):
        state = sim.step(controller.act(state, sim.heightmap(state)))
        row = []
        for link in knees:
            low, high = pb.getAABB(sim.robot, link, physicsClientId=sim.client)
            ground = float(sim.terrain.height_at((low[0] + high[0]) / 2, (low[1] + high[1]) / 2))
            row.append(low[2] - ground)
        rows.append(row)
        if sim.flipped(state):
            break
    return np.array(rows), float(state[0] - start_x)


def measure(spec: str, design: str, terrain: str, height_cm: float) -> dict:
    d, t = Design.from_string(design), make_terrain(terrain, height_cm)
    with Simulator(d, t) as sim:
        controller = make_controller(spec, d, terrain=t, steps=STEPS)
        episodes = []
        for seed in SEEDS:
            gaps, distance = episode_clearances(sim, controller, seed, STEPS)
            episodes.append({"seed": seed, "distance_m": distance,
                             "p95_cm": float(np.percentile(gaps, 95) * 100),
                             "p99_cm": float(np.percentile(gaps, 99) * 100),
                             "share_above_riser": float((gaps > RISER_M).mean())})
    mean = {k: float(np.mean([e[k] for e in episodes])) for k in ("distance_m", "p95_cm", "p99_cm",
                                                                  "share_above_riser")}
    return {"design": design, "terrain": terrain, "height_cm": height_cm, "episodes": episodes, **mean}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("controllers", nargs="*", help="NAME=SPEC or SPEC")
    parser.add_argument("--sweep", type=Path, help="a sweep folder: the tripod and every finished trial's policy")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    if args.sweep is not None:
        trials = sorted(p.parent for p in (args.sweep / "trials").glob("*/table1.json"))
        args.controllers = ["tripod", *[f"{t.name}={t / 'policy-best.pt'}" for t in trials], *args.controllers]
    if not args.controllers:
        parser.error("give controllers or --sweep")
    torch.set_num_threads(1)
    out = {"designs": list(DESIGNS), "terrains": [f"{t} {h:g} cm" for t, h in TERRAINS], "seeds": list(SEEDS),
           "steps": STEPS, "controllers": {}}
    for item in args.controllers:
        name, _, spec = item.rpartition("=")
        name = name or spec
        rows = []
        for design in DESIGNS:
            for terrain, height in TERRAINS:
                r = measure(spec, design, terrain, height)
                rows.append(r)
                print(f"{name:<10} {design} {terrain:<6} {height:4.0f} cm  distance {r['distance_m']:5.2f} m  "
                      f"feet p95 {r['p95_cm']:4.1f} cm  p99 {r['p99_cm']:4.1f} cm  "
                      f"above 10 cm {100 * r['share_above_riser']:4.1f} %", flush=True)
        out["controllers"][name] = {"spec": spec, "rows": rows}
    files.write_text(args.out, json.dumps(out, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
