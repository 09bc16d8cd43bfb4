"""Does a policy use its heightmap? The same perturbed starts, once with the terrain's heightmap and once with a flat
one (every cell set to the terrain height under the body), on each training design.

    python results/session15/blind_heightmap.py CHECKPOINT TERRAIN HEIGHT_CM [--episodes 4] [--out FILE.json]
"""

import argparse
import json

import numpy as np
import torch

from modbot.control.registry import make_controller
from modbot.design.design import Design
from modbot.sim.config import SimConfig
from modbot.sim.rollout import run_episode
from modbot.sim.simulator import Simulator
from modbot.terrain import make_terrain

DESIGNS = ("wllllw", "lwllwl", "llwwll")


class FlatHeightmap:
    """Wraps a controller; it sees level ground at the height under the body centre wherever it stands."""

    def __init__(self, inner):
        self.inner = inner

    def reset(self, seed):
        self.inner.reset(seed)

    def act(self, state, heightmap):
        centre = heightmap[heightmap.shape[0] // 2, heightmap.shape[1] // 2]
        return self.inner.act(state, np.full_like(heightmap, centre))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoint")
    parser.add_argument("terrain")
    parser.add_argument("height_cm", type=float)
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--out")
    args = parser.parse_args()
    torch.set_num_threads(1)
    rows = []
    for name in DESIGNS:
        design = Design.from_string(name)
        sim = Simulator(design, make_terrain(args.terrain, args.height_cm, 0), SimConfig())
        for heightmap in ("terrain", "flat"):
            controller = make_controller(args.checkpoint, design, sim.config.control_dt)
            if heightmap == "flat":
                controller = FlatHeightmap(controller)
            distances = [round(run_episode(sim, controller, 200, seed).distance, 3) for seed in range(args.episodes)]
            rows.append({"design": name, "terrain": args.terrain, "height_cm": args.height_cm,
                         "heightmap": heightmap, "distances": distances, "mean": float(np.mean(distances))})
            print(f"{name} {args.terrain} {args.height_cm:g} cm, {heightmap:<7} heightmap: "
                  f"{rows[-1]['mean']:.2f} m {distances}", flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"checkpoint": args.checkpoint, "rows": rows}, f, indent=2)


if __name__ == "__main__":
    main()
