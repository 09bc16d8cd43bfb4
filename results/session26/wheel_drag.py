"""Do the wheels turn the held-out designs? Run a controller on flat ground as it is, with frictionless tyres
(the wheels carry load but push nothing sideways or along), and with drive motors k times faster (X8-9: 3.14 rad/s
× 0.105 m = 0.33 m/s at the tyre), and print per design the forward speed, the tyres' slip (horizontal speed of
each wheel's lowest point over the ground: 0 when it rolls) and the yaw turned (3 perturbed starts each).

    python results/session26/wheel_drag.py CONTROLLER DESIGN[,DESIGN...] [STEPS] [K]
"""
import sys

import numpy as np
import pybullet as pb

from modbot.control.registry import make_controller
from modbot.design.design import Design
from modbot.sim.config import SimConfig
from modbot.sim.layout import BODY_STATE
from modbot.sim.simulator import Simulator
from modbot.terrain import make_terrain

X, YAW = BODY_STATE.index("x"), BODY_STATE.index("yaw")


def tyre_slip(sim: Simulator) -> float:
    return float(np.linalg.norm(sim.tyre_velocities()[:, :2], axis=1).mean())


def run(spec: str, design: Design, steps: int, variant: str, k: float) -> str:
    sim = Simulator(design, make_terrain("flat", 0.0, 0), SimConfig())
    if variant == "frictionless":
        for j in sim.drive_joints:
            pb.changeDynamics(sim.robot, j, lateralFriction=0.0, physicsClientId=sim.client)
    if variant == "fast":
        sim.max_speed = np.where(np.isin(sim.joints, sim.drive_joints), k * sim.max_speed, sim.max_speed)
    controller = make_controller(spec, design, terrain=sim.terrain)
    speed, slip, turned = [], [], []
    for seed in range(3):
        state = sim.reset(seed=3000 + seed)
        controller.reset(3000 + seed)
        start = state.copy()
        for _ in range(steps):
            state = sim.step(controller.act(state, sim.heightmap(state)))
            slip.append(tyre_slip(sim))
        speed.append((state[X] - start[X]) / (steps * sim.config.control_dt))
        turned.append(state[YAW] - start[YAW])
    sim.close()
    return (f"{variant:>12}: forward {np.mean(speed):.2f} m/s, tyre slip {np.mean(slip):.2f} m/s, turned "
            f"{' '.join(f'{t:+.2f}' for t in turned)} rad")


spec = sys.argv[1]
steps = int(sys.argv[3]) if len(sys.argv) > 3 else 120
k = float(sys.argv[4]) if len(sys.argv) > 4 else 3.0
for name in sys.argv[2].split(","):
    for variant in ("as built", "frictionless", "fast"):
        print(f"{name} {run(spec, Design.from_string(name), steps, variant, k)}", flush=True)
