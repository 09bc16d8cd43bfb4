"""Where does a controller stall on a riser? Runs one episode and, every 10 control steps, prints the body's x, z and
pitch and which robot links touch the terrain (and how hard), so a stall shows whether the body, a foot or a wheel
meets the riser.

    python results/session16/riser_contacts.py CONTROLLER DESIGN TERRAIN HEIGHT_CM [--seed 0] [--steps 200]
"""

import argparse
from collections import defaultdict

import pybullet as pb
import torch

from modbot.control.registry import make_controller
from modbot.design.design import Design
from modbot.sim.config import SimConfig
from modbot.sim.simulator import Simulator
from modbot.terrain import make_terrain


def link_names(sim: Simulator) -> dict[int, str]:
    names = {-1: "body"}
    for j in range(pb.getNumJoints(sim.robot, physicsClientId=sim.client)):
        names[j] = pb.getJointInfo(sim.robot, j, physicsClientId=sim.client)[12].decode()
    return names


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("controller")
    parser.add_argument("design")
    parser.add_argument("terrain")
    parser.add_argument("height_cm", type=float)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=200)
    args = parser.parse_args()
    torch.set_num_threads(1)
    design = Design.from_string(args.design)
    sim = Simulator(design, make_terrain(args.terrain, args.height_cm, 0), SimConfig())
    names = link_names(sim)
    controller = make_controller(args.controller, design, sim.config.control_dt)
    state = sim.reset(seed=args.seed)
    controller.reset(args.seed)
    for step in range(args.steps + 1):
        heightmap = sim.heightmap(state)
        if step % 10 == 0:
            pos, orn = pb.getBasePositionAndOrientation(sim.robot, physicsClientId=sim.client)
            pitch = pb.getEulerFromQuaternion(orn)[1]
            force = defaultdict(float)
            for tid in sim.terrain_ids:
                for c in pb.getContactPoints(sim.robot, tid, physicsClientId=sim.client):
                    force[names[c[3]]] += c[9]
            touching = ", ".join(f"{k}:{v:.0f}N" for k, v in sorted(force.items()))
            below = heightmap[10, 10]  # terrain under the body centre, relative to the body
            print(f"step {step:3d} x {pos[0]:5.2f} z {pos[2]:5.2f} (ground {below:+.2f}) pitch {pitch:+.2f} "
                  f"| {touching}")
        if step == args.steps:
            break
        state = sim.step(controller.act(state, heightmap))


if __name__ == "__main__":
    main()
