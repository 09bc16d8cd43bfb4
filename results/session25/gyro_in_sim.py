"""The other half of ``drift_response.py``, in the simulator: run a policy on flat ground with a phantom yaw rate
added to the gyro it reads (rad/s; the body itself is not pushed) and print the mean yaw the robot really turns
after k steps (3 perturbed starts per design). A policy whose steering the model predicts well turns here as
``drift_response.py`` imagined (on flat ground the imagined own turn does not depend on the drift's heading).

    python results/session25/gyro_in_sim.py POLICY_FILE DESIGN[,DESIGN...]
"""
import sys

import numpy as np

from modbot.control.registry import make_controller
from modbot.design.design import Design
from modbot.sim.config import SimConfig
from modbot.sim.layout import BODY_STATE
from modbot.sim.rollout import run_episode
from modbot.sim.simulator import Simulator
from modbot.terrain import make_terrain

STEPS, OFFSETS, WZ, YAW = (12, 24, 48), (-0.3, 0.0, 0.3), BODY_STATE.index("wz"), BODY_STATE.index("yaw")


class GyroOffset:
    """``inner`` controller reading ``offset`` rad/s more body yaw rate than there is."""

    def __init__(self, inner, offset: float):
        self.inner, self.offset = inner, offset
        self.name = f"{inner.name}+gyro{offset:+g}"

    def reset(self, seed=None):
        self.inner.reset(seed)

    def act(self, state, heightmap):
        read = np.array(state, dtype=float)
        read[WZ] += self.offset
        return self.inner.act(read, heightmap)


policy_file = sys.argv[1]
for name in sys.argv[2].split(","):
    design = Design.from_string(name)
    sim = Simulator(design, make_terrain("flat", 0.0, 0), SimConfig())
    policy = make_controller(policy_file, design, terrain=sim.terrain)  # run_episode resets it
    cells = []
    for offset in OFFSETS:
        controller = GyroOffset(policy, offset)
        turns = []
        for seed in range(3):
            s = run_episode(sim, controller, max(STEPS), 2000 + seed).states
            turns.append([s[min(k, len(s) - 1), YAW] - s[0, YAW] for k in STEPS])
        cells.append(f"gyro {offset:+.1f}: " + " ".join(f"{v:+.2f}" for v in np.mean(turns, 0)))
    print(f"{policy_file} {name}, yaw turned after {STEPS} steps (rad): " + " | ".join(cells))
