"""Heading drift of a controller: mean forward distance and |yaw| at steps 50, 100 and 200 of three 200-step
episodes per design from fresh perturbed starts (an episode that ends early counts its last state).

    python results/session5/heading.py CONTROLLER TERRAIN HEIGHT_CM DESIGN[,DESIGN...]
"""
import sys

import numpy as np

from modbot.sim.parallel import EpisodeJob, run_job

controller, terrain, height = sys.argv[1], sys.argv[2], float(sys.argv[3])
for design in sys.argv[4].split(","):
    rows = []
    for seed in range(3):
        s = run_job(EpisodeJob(design=design, terrain=terrain, height_cm=height, controller=controller,
                               seed=1000 + seed, steps=200, terrain_seed=0)).states
        at = [min(k, len(s) - 1) for k in (50, 100, 199)]
        rows.append([s[k, 0] - s[0, 0] for k in at] + [abs(s[k, 5]) for k in at])
    m = np.mean(rows, 0)
    print(f"{controller} {design} {terrain} {height:g} cm: x at 50/100/200 {m[0]:+.2f} {m[1]:+.2f} {m[2]:+.2f} m, "
          f"|yaw| {m[3]:.2f} {m[4]:.2f} {m[5]:.2f} rad")
