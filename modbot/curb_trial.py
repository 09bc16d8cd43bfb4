"""The paper's curb trial: the hexapod reset one metre before a roadside curb, 20 s of control, did it get up?

Three arms, as in the paper ("Robot demonstrations"): the visual-motor policy; the alternating tripod baseline
"with the step size high enough to step on to the curb" (its swing lift raised to the curb height plus a margin,
``tripod:lift=...``); and the policy blindfolded (``modbot.sim.blindfold``: it sees level ground). Each arm runs
the same perturbed starts on the ``curb`` terrain (one riser at x = 1 m, exactly the height asked for). A start
succeeds when the robot ends upright with its whole body plate past the riser (body centre at least half the
plate's length beyond it), i.e. standing on the pavement, not leaning on the edge.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from modbot.design.catalog import CATALOG
from modbot.sim.layout import CONTROL_DT
from modbot.control.parallel import EpisodeJob, run_jobs
from modbot.terrain import load_terrain_spec, make_terrain

TERRAIN = "curb"
STEPS = round(20.0 / CONTROL_DT)  # the paper's 20 s: 240 control steps at 12 Hz
LIFT_MARGIN_M = 0.03  # a 20 mm foot clears the edge with 1 cm to spare
PAST = CATALOG.body.size[0] / 2  # body centre this far beyond the riser: the whole plate is over the pavement


def baseline_spec(height_cm: float, lift_m: float | None = None) -> str:
    """The raised-step tripod for a curb of ``height_cm``: lift = the curb height + margin unless given."""
    lift = height_cm / 100.0 + LIFT_MARGIN_M if lift_m is None else lift_m
    return f"tripod:lift={lift:.3f}"


def curb_trial(policy: str, heights_cm: list[float], starts: int = 5, steps: int = STEPS, design: str = "llllll",
               baseline_lift_m: float | None = None, seed: int = 0, workers: int | None = None,
               progress: bool = True) -> list[dict]:
    """One row per height × arm: successes out of ``starts``, each start's final body x and whether it flipped."""
    curb_x = load_terrain_spec(TERRAIN).start_x
    for h in heights_cm:
        make_terrain(TERRAIN, h)  # an impossible height fails here, before any episode runs
    arms = []
    for h in heights_cm:
        arms += [(h, "policy", policy, False), (h, "baseline", baseline_spec(h, baseline_lift_m), False),
                 (h, "blindfolded policy", policy, True)]
    jobs = [EpisodeJob(design=design, terrain=TERRAIN, height_cm=h, controller=c, seed=seed * 1000 + k, steps=steps,
                       terrain_seed=seed, blind=blind) for h, _, c, blind in arms for k in range(starts)]
    runs = run_jobs(jobs, workers=workers, progress=progress, desc=f"curb trial {Path(policy).name}")
    rows = []
    for i, (h, arm, controller, blind) in enumerate(arms):
        mine = runs[i * starts:(i + 1) * starts]
        end_x = [round(float(r.states[-1, 0]), 3) for r in mine]
        ok = [bool(x - curb_x >= PAST and not r.flipped) for x, r in zip(end_x, mine)]
        rows.append({"height_cm": h, "arm": arm, "controller": controller, "blind": blind, "design": design,
                     "starts": starts, "steps": steps, "successes": int(sum(ok)), "success": ok,
                     "end_x": end_x, "mean_end_x": round(float(np.mean(end_x)), 3),
                     "flipped": int(sum(r.flipped for r in mine)), "curb_x": curb_x, "past_m": PAST})
    return rows


def format_trial(rows: list[dict]) -> str:
    header = f"{'height':>7}  {'arm':<20} {'controller':<24} {'successes':>9}  {'mean end x (m)':>14}  flipped"
    lines = [header, "-" * len(header)]
    for r in rows:
        lines.append(f"{r['height_cm']:>5g}cm  {r['arm']:<20} {Path(r['controller']).name:<24} "
                     f"{r['successes']:>4d}/{r['starts']:<4d}  {r['mean_end_x']:>14.2f}  {r['flipped']:>7d}")
    return "\n".join(lines)
