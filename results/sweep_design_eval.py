"""Each trial's best policy of a sweep on one design and terrain, in today's simulator, and the arms seed-paired.

    python results/sweep_design_eval.py SWEEP_DIR --design lwllwl --terrain flat [--episodes 10 --steps 200]
        [--substeps N] --out results/FILE.json

A sweep's own report is Table 1 (training and held-out designs on stairs, curbs and staggered blocks). A small
preset trained on one design on flat ground (``learn-check``) moves little there; this script measures what such a
preset learns -- the trial's ``policy-best.pt`` on its own design and terrain, as ``tests/test_learning.py`` does --
every trial in the same simulator (``--substeps``: its physics sub-steps; default: today's ``SimConfig``), and
pairs every arm against the sweep's first arm over the seeds both have (``modbot.sweep.stats.paired``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sweep")
    parser.add_argument("--design", required=True)
    parser.add_argument("--terrain", required=True)
    parser.add_argument("--height-cm", type=float, default=0.0)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--substeps", type=int, default=None)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)

    sweep = Path(args.sweep)
    try:
        spec = json.loads((sweep / "sweep.json").read_text())
        arms = [a["name"] for a in spec["arms"]]
    except (OSError, ValueError, KeyError, TypeError):
        print(f"sweep_design_eval: {sweep}: not a sweep folder (no readable sweep.json with arms)", file=sys.stderr)
        return 2
    from modbot.control.parallel import EpisodeJob, run_jobs
    from modbot.sim.config import SimConfig
    from modbot.sweep.stats import paired, summarise

    sim = SimConfig() if args.substeps is None else SimConfig(substeps=args.substeps)
    trials = sorted(p for p in (sweep / "trials").glob("*/policy-best.pt"))
    found: dict[str, dict[int, Path]] = {a: {} for a in arms}
    for policy in trials:
        arm, _, seed = policy.parent.name.rpartition("-s")
        if arm in found and seed.isdigit():
            found[arm][int(seed)] = policy
    jobs, keys = [], []
    for arm, seeds in found.items():
        for seed, policy in sorted(seeds.items()):
            for k in range(args.episodes):
                jobs.append(EpisodeJob(design=args.design, terrain=args.terrain, height_cm=args.height_cm,
                                       controller=str(policy), seed=k, steps=args.steps, sim=sim))
                keys.append((arm, seed))
    if not jobs:
        print(f"sweep_design_eval: {sweep}: no trial has a policy-best.pt yet", file=sys.stderr)
        return 2
    runs = run_jobs(jobs, workers=args.workers, progress=False)
    per: dict[str, dict[int, list[float]]] = {a: {} for a in arms}
    flips: dict[str, int] = {a: 0 for a in arms}
    for (arm, seed), run in zip(keys, runs):
        per[arm].setdefault(seed, []).append(run.distance)
        flips[arm] += int(run.flipped)
    means = {arm: {s: float(np.mean(v)) for s, v in seeds.items()} for arm, seeds in per.items()}
    result = {"sweep": str(sweep), "design": args.design, "terrain": args.terrain, "height_cm": args.height_cm,
              "episodes": args.episodes, "steps": args.steps, "physics_dt": sim.physics_dt, "substeps": sim.substeps,
              "per_arm": {arm: {"per_seed_mean_m": {str(s): round(m, 4) for s, m in means[arm].items()},
                                "flipped_episodes": flips[arm], **summarise(list(means[arm].values()))}
                          for arm in arms},
              "paired": {arm: paired(means[arm], means[arms[0]]) for arm in arms[1:]}}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    for arm in arms:
        s = result["per_arm"][arm]
        print(f"{arm}: mean {s['mean']:.3f} m over {s['n']} seeds " +
              " ".join(f"s{k}={v:.2f}" for k, v in s["per_seed_mean_m"].items()))
    for arm, p in result["paired"].items():
        ci = f"[{p['ci'][0]:.3f}, {p['ci'][1]:.3f}]" if p["ci"] else "none"
        print(f"{arm} - {arms[0]}: {p['mean']:+.3f} m, 95 % interval {ci} over {len(p['seeds'])} paired seeds: "
              f"{p['verdict']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
