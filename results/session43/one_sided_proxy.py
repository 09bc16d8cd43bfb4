"""Can the training designs foretell the held-out ones? Every selection candidate of a run drives the training designs
with the commands of one side's modules (ports 1-3, then ports 4-6) scaled by GAIN, a steady one-sided pull like
that of a left-right asymmetric design; its mean distance is printed beside the candidate's Table 1 mean on the
held-out designs, with the correlation of the two over the candidates. A diagnosis of Session 43.

    python results/session43/one_sided_proxy.py runs/s42-preset-s3 results/session42/s42-preset-s3
"""

import argparse
import json
from multiprocessing import get_context
from pathlib import Path

import numpy as np

SIDES = {"left": (1, 2, 3), "right": (4, 5, 6)}
_SIMULATORS: dict = {}  # per worker process, as in modbot.sim.parallel: a reset rebuilds the world, so reuse is safe
_POLICIES: dict = {}


class OneSided:
    """A policy whose commands reach the joints scaled per joint (1 on the strong side, GAIN on the weak one)."""

    name = "one-sided"

    def __init__(self, inner, scale: np.ndarray):
        self.inner, self.scale = inner, scale

    def reset(self, seed=None):
        self.inner.reset(seed)

    def act(self, state, heightmap):
        return self.inner.act(state, heightmap) * self.scale


def episode(job: tuple) -> float:
    """One episode of one candidate with one side weakened; its forward distance, m."""
    import torch

    from modbot.design.catalog import CATALOG
    from modbot.design.design import Design
    from modbot.sim.rollout import run_episode
    from modbot.sim.simulator import Simulator
    from modbot.terrain import make_terrain
    from modbot.train.checkpoint import load_policy_controller

    torch.set_num_threads(1)
    policy, design_name, terrain, height_cm, side, gain, seed, steps = job
    design = Design.from_string(design_name)
    scale = np.concatenate([np.full(len(CATALOG.module(n.type).joints), gain if n.port in SIDES[side] else 1.0)
                            for n in design.modules])
    sim = _SIMULATORS.get((design_name, terrain, height_cm))
    if sim is None:
        sim = _SIMULATORS[design_name, terrain, height_cm] = Simulator(design, make_terrain(terrain, height_cm, 0))
    inner = _POLICIES.get((policy, design_name))
    if inner is None:
        inner = _POLICIES[policy, design_name] = load_policy_controller(policy, design)
    return run_episode(sim, OneSided(inner, scale), steps, seed).distance


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="run directory with policies/iterNNN.pt")
    parser.add_argument("kept", type=Path, help="its kept files: selection.json and the candidates' Table 1 files")
    parser.add_argument("--gain", type=float, default=0.6, help="command scale of the weakened side")
    parser.add_argument("--episodes", type=int, default=5, help="episodes per design, terrain and side")
    parser.add_argument("--height-cm", type=float, default=2.0, help="feature height of the terrains, cm")
    args = parser.parse_args()
    selection = json.loads((args.kept / "selection.json").read_text())
    designs = list(selection["height_cm"])
    jobs, owners = [], []
    for c in selection["candidates"]:
        it = c["iteration"]
        for d in designs:
            for terrain in ("stairs", "curbs"):
                for side in SIDES:
                    for k in range(args.episodes):
                        jobs.append((str(args.run / "policies" / f"iter{it:03d}.pt"), d, terrain, args.height_cm,
                                     side, args.gain, 1000 + k, 200))
                        owners.append(it)
    with get_context("spawn").Pool(2) as pool:
        distances = pool.map(episode, jobs, chunksize=4)
    proxy, held = [], []
    print("| iteration | one-sided training designs (m) | Table 1, held-out designs (m) |")
    print("|---|---|---|")
    for c in selection["candidates"]:
        it = c["iteration"]
        name = "table1.json" if it == selection["winner"] else f"table1-iter{it:03d}.json"
        rows = json.loads((args.kept / name).read_text())["table"]
        p = float(np.mean([x for x, o in zip(distances, owners) if o == it]))
        h = float(np.mean([r["controller"] for r in rows if r["designs"] == "unseen"]))
        proxy.append(p)
        held.append(h)
        print(f"| {it} | {p:.2f} | {h:.2f} |")
    print(f"correlation over {len(proxy)} candidates: {np.corrcoef(proxy, held)[0, 1]:.2f}")


if __name__ == "__main__":
    main()
