"""Posture of a controller: forward distance, mean squared leg-joint distance from the nominal stance (rad²),
mean body pitch and height, mean |action| and end |yaw|, over one 200-step episode per design from a perturbed start.

    python results/session8/posture.py CONTROLLER TERRAIN HEIGHT_CM DESIGN[,DESIGN...]
"""
import sys

import numpy as np

from modbot.design.catalog import CATALOG
from modbot.design.design import Design
from modbot.sim.layout import DesignLayout
from modbot.sim.parallel import EpisodeJob, run_job

controller, terrain, height = sys.argv[1], sys.argv[2], float(sys.argv[3])
nominal = np.array([j.nominal for j in CATALOG.leg.joints])
for design in sys.argv[4].split(","):
    t = run_job(EpisodeJob(design=design, terrain=terrain, height_cm=height, controller=controller, seed=1000,
                           steps=200))
    s = t.states
    layout = DesignLayout.of(Design.from_string(design))
    legs = [s[:, sl][:, :3] - nominal for node, sl in zip(layout.design.nodes, layout.state_slices)
            if node.type == "leg"]
    stance = float(np.mean(np.concatenate(legs, 1) ** 2)) if legs else 0.0
    print(f"{controller} {design} {terrain} {height:g} cm: x {s[-1, 0] - s[0, 0]:+.2f} m, stance {stance:.3f} rad², "
          f"pitch {s[:, 4].mean():+.2f} rad, z {s[:, 2].mean():.3f} m, |a| {np.abs(t.actions).mean():.2f}, "
          f"|yaw| {abs(s[-1, 5]):.2f} rad")
