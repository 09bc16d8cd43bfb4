"""How far a controller swings its leg joints from the nominal stance: one 200-step episode per training design.

Per design: forward distance, the 95th percentile of |angle − nominal| per leg joint (hip, shoulder = lift, knee),
the share of leg-joint samples more than BAND rad from nominal, the plain stance term's mean (rad²) and the banded
one's (excess beyond BAND, squared). Written to see whether the designs that stall at 10 cm risers lift their legs
less than the ones that climb, and what a stance band would charge for it.

    python results/session19/leg_excursion.py CONTROLLER[,CONTROLLER...] [--terrain stairs] [--height-cm 10]
        [--band 0.35] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from modbot.design.catalog import CATALOG
from modbot.design.design import Design
from modbot.sim.layout import DesignLayout
from modbot.sim.parallel import EpisodeJob, run_job

DESIGNS = ("wllllw", "lwllwl", "llwwll")


def leg_offsets(states: np.ndarray, design: str) -> np.ndarray:
    """-> (steps, legs, 3) leg joint angles minus nominal."""
    nominal = np.array([j.nominal for j in CATALOG.leg.joints])
    layout = DesignLayout.of(Design.from_string(design))
    return np.stack([states[:, sl][:, :3] - nominal for node, sl in zip(layout.design.nodes, layout.state_slices)
                     if node.type == "leg"], 1)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("controllers", help="comma-separated: tripod or checkpoint paths")
    p.add_argument("--terrain", default="stairs")
    p.add_argument("--height-cm", type=float, default=10.0)
    p.add_argument("--band", type=float, default=0.35, help="rad")
    p.add_argument("--out", type=Path)
    args = p.parse_args()
    rows = []
    for controller in args.controllers.split(","):
        for design in DESIGNS:
            t = run_job(EpisodeJob(design=design, terrain=args.terrain, height_cm=args.height_cm,
                                   controller=controller, seed=1000, steps=200))
            dev = leg_offsets(t.states, design)
            mag = np.abs(dev)
            row = {"controller": controller, "design": design, "distance": float(t.states[-1, 0] - t.states[0, 0]),
                   "p95_abs_offset": dict(zip(("hip", "shoulder", "knee"),
                                              (float(np.percentile(mag[..., j], 95)) for j in range(3)))),
                   "share_beyond_band": float(np.mean(mag > args.band)),
                   "stance_plain": float(np.mean(dev ** 2)),
                   "stance_banded": float(np.mean(np.clip(mag - args.band, 0, None) ** 2))}
            rows.append(row)
            q = row["p95_abs_offset"]
            print(f"{controller} {design}: {row['distance']:+.2f} m, p95 |offset| hip / shoulder / knee "
                  f"{q['hip']:.2f} / {q['shoulder']:.2f} / {q['knee']:.2f} rad, beyond {args.band} rad "
                  f"{row['share_beyond_band']:.3f}, stance {row['stance_plain']:.3f} rad² (banded "
                  f"{row['stance_banded']:.4f})")
    if args.out:
        args.out.write_text(json.dumps({"terrain": args.terrain, "height_cm": args.height_cm, "band": args.band,
                                        "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
