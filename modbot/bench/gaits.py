"""The hand-made baseline on every design: each design's gait family and stability verdict, and for each design the
check accepts, the distance the ``tripod`` controller walks on flat ground and how often it flips.

Targets (issue "Simulation v2", point 2): every accepted design at least ``TARGET_ANY`` m in 200 steps without
flipping, every six-limb design at least ``TARGET_SIX_LIMBS`` m. ``sample`` evaluates that many designs per
family (spread over the family's designs in port-string order) instead of all of them, for quick iterations.
"""

from __future__ import annotations

import itertools
import multiprocessing as mp
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed

import numpy as np
from tqdm import tqdm

from modbot.cores import usable_cores
from modbot.design.design import Design
from modbot.design.stability import check_design
from modbot.control.parallel import _init_worker

TARGET_ANY = 3.0  # m, every design the stability check accepts
TARGET_SIX_LIMBS = 4.5  # m, every design with all six ports filled


def all_designs() -> list[Design]:
    """The 728 designs: every port string of l, w, n but the empty one."""
    return [Design.from_string("".join(p)) for p in itertools.product("lwn", repeat=6) if "".join(p) != "nnnnnn"]


def _spread_sample(designs: list[Design], families: list[str], per_family: int) -> list[Design]:
    """Up to ``per_family`` designs of each family, spread evenly over its designs in the order given."""
    by_family: dict[str, list[Design]] = {}
    for design, family in zip(designs, families):
        by_family.setdefault(family, []).append(design)
    out = []
    for members in by_family.values():
        picks = np.unique(np.linspace(0, len(members) - 1, min(per_family, len(members))).round().astype(int))
        out += [members[i] for i in picks]
    return out


def walk_design(letters: str, episodes: int, steps: int) -> dict:
    """The evaluation protocol's episodes of the baseline on one design on flat ground (seeds 0..episodes-1, as
    ``modbot eval --seed 0`` runs them), in one simulator that is closed afterwards: a worker that kept one
    simulator per design, as the training pool does, would hold hundreds of worlds (gigabytes) by the end."""
    from modbot.control.registry import make_controller
    from modbot.sim.config import SimConfig
    from modbot.sim.rollout import run_episode
    from modbot.sim.simulator import Simulator
    from modbot.terrain import make_terrain

    design = Design.from_string(letters)
    config = SimConfig()
    with Simulator(design, make_terrain("flat", 10.0, 0), config) as sim:
        controller = make_controller("tripod", design, config.control_dt)
        runs = [run_episode(sim, controller, steps, seed) for seed in range(episodes)]
    distances = [round(r.distance, 4) for r in runs]
    return {"distances": distances, "mean": float(np.mean(distances)), "flipped": int(sum(r.flipped for r in runs))}


def _walk(designs: list[Design], episodes: int, steps: int, workers: int | None,
          progress: bool) -> tuple[dict[str, dict], dict[str, str]]:
    """Each design's episodes, in worker processes, one task per design; the designs whose episodes raised (e.g.
    a URDF the simulator cannot load) are reported apart: one failing design must not void the others' figures."""
    workers = workers or usable_cores()
    walked, failed = {}, {}
    bar = tqdm(total=len(designs), desc="bench gaits", disable=not progress, unit="design", dynamic_ncols=True)
    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_init_worker,
                             initargs=(os.getpid(),)) as pool:
        futures = {pool.submit(walk_design, d.to_string(), episodes, steps): d.to_string() for d in designs}
        for future in as_completed(futures):
            letters = futures[future]
            try:
                walked[letters] = future.result()
            except Exception as err:  # noqa: BLE001 -- recorded per design, reported in the JSON
                failed[letters] = f"{type(err).__name__}: {str(err).splitlines()[0][:200]}"
            bar.update()
    bar.close()
    return walked, failed


def benchmark_gaits(episodes: int = 2, steps: int = 200, sample: int | None = None, designs: list[str] | None = None,
                    workers: int | None = None, progress: bool = True) -> dict:
    t0 = time.perf_counter()
    pool = [Design.from_string(d) for d in designs] if designs else all_designs()
    reports = {d.to_string(): check_design(d) for d in pool}
    accepted = [d for d in pool if reports[d.to_string()].accepted]
    if sample:
        accepted = _spread_sample(accepted, [reports[d.to_string()].family for d in accepted], sample)
    walked, failed = _walk(accepted, episodes, steps, workers, progress)
    per_design = []
    for d in pool:
        rep = reports[d.to_string()]
        entry = {"design": d.to_string(), "family": rep.family, "balance": rep.balance, "accepted": rep.accepted,
                 "standing_margin_m": round(rep.standing_margin, 4),
                 "phase_margins_m": [round(m, 4) for m in rep.phase_margins], "reason": rep.reason}
        row = walked.get(d.to_string())
        if d.to_string() in failed:
            entry.update({"error": failed[d.to_string()], "meets_target": False})
        elif row is not None:
            six = all(p is not None for p in d.ports)
            target = TARGET_SIX_LIMBS if six else TARGET_ANY
            entry.update({"distances_m": row["distances"], "mean_m": round(row["mean"], 4),
                          "min_m": round(min(row["distances"]), 4), "flips": row["flipped"], "target_m": target,
                          "meets_target": bool(min(row["distances"]) >= target and row["flipped"] == 0)})
        per_design.append(entry)
    evaluated = [e for e in per_design if "mean_m" in e or "error" in e]
    families: dict[str, dict] = {}
    for e in per_design:
        f = families.setdefault(e["family"], {"designs": 0, "accepted": 0, "evaluated": 0, "meet_target": 0,
                                              "min_distance_m": None, "flips": 0})
        f["designs"] += 1
        f["accepted"] += e["accepted"]
        if "error" in e:
            f["evaluated"] += 1
            f["errors"] = f.get("errors", 0) + 1
        elif "mean_m" in e:
            f["evaluated"] += 1
            f["meet_target"] += e["meets_target"]
            f["flips"] += e["flips"]
            f["min_distance_m"] = e["min_m"] if f["min_distance_m"] is None else min(f["min_distance_m"], e["min_m"])
    return {
        "protocol": {"terrain": "flat", "episodes": episodes, "steps": steps, "seed": 0,
                     "sample_per_family": sample, "controller": "tripod"},
        "targets_m": {"accepted_designs": TARGET_ANY, "six_limb_designs": TARGET_SIX_LIMBS},
        "designs": len(pool), "accepted": sum(r.accepted for r in reports.values()), "evaluated": len(evaluated),
        "meet_target": sum(e["meets_target"] for e in evaluated),
        "missed": [e["design"] for e in evaluated if not e["meets_target"]],
        "errors": failed,
        "families": families,
        "seconds": round(time.perf_counter() - t0, 1),
        "per_design": per_design,
    }
