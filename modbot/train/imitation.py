"""Fine-tuning by imitation: the policy learns a new design's climb from a gait tuned to that design.

Why: fine-tuning through the learned model (the MBRL iterations) and direct search in the simulator both left the
policy stopped at the first 10 cm riser (docs/results.md, "Fine-tuning a new design"), while the baseline gait
with its feet lifted higher climbs several. So, with ``imitation.enabled``:

    before iteration 1: run every candidate gait (``imitation.gaits``) at ``search_height_cm`` on training draws;
                        the one with the longest mean distance is the demonstrator
    each iteration:     demonstrations: the demonstrator on every training terrain × ``heights_cm``, with noise on
                        what it executes, labelled with what it would command (``gait_labels``)
                        → behaviour cloning on all demonstrations so far (``modbot.learn.imitation``)
                        → the usual evaluation, ``policy-best.pt`` and final selection

The policy keeps its networks, its heightmap and its one-step latency; what it learns is its own closed-loop map
from what it observes (no clock; its heading only with ``policy.observe_heading``) to commands, so it can end above
or below the gait it imitates.
"""

from __future__ import annotations

import dataclasses
import time
from typing import TYPE_CHECKING

import numpy as np
import torch

from modbot.control.registry import make_controller
from modbot.design.design import Design
from modbot.learn.imitation import Demonstrations, clone
from modbot.terrain.draws import draw_seed

if TYPE_CHECKING:
    from modbot.train.trainer import Trainer

SEARCH_DRAWS = 1 << 20  # the search's training draws start here, far above any iteration's index
DRAWS_PER_ITERATION = 1 << 12


def gait_labels(spec: str, design: Design | str, states: np.ndarray, heightmaps: np.ndarray | None = None
                ) -> np.ndarray:
    """``(T, A)``: what the gait ``spec`` commands at each of ``states[:-1]`` (``(T+1, S)``, one episode from its
    start), its clock running with the episode's steps as when it drives; ``heightmaps`` (``(T+1, 21, 21)``, the
    episode's own) for a gait that reads them (``tripod:sighted=true``)."""
    design = design if isinstance(design, Design) else Design.from_string(design)
    gait = make_controller(spec, design)
    gait.reset(0)
    states = np.asarray(states, dtype=float)[:-1]
    seen = [None] * len(states) if heightmaps is None else np.asarray(heightmaps, dtype=float)
    return np.stack([np.asarray(gait.act(s, h), dtype=np.float32) for s, h in zip(states, seen)])


def choose_demonstrator(trainer: Trainer) -> str:
    """The candidate gait that goes furthest at ``search_height_cm`` (mean over designs, terrains and episodes,
    every candidate on the same training draws and starts); logged with every candidate's distance."""
    cfg = trainer.config.imitation
    height = cfg.search_height_cm
    draws = [draw_seed("train", trainer.config.seed, SEARCH_DRAWS + k) for k in range(cfg.search_episodes)]
    starts = trainer._jobs("", lambda _: trainer._envs_at(height), cfg.search_episodes, cfg.steps,
                           trainer.designs, draws)
    jobs = [dataclasses.replace(job, controller=gait) for gait in cfg.gaits for job in starts]
    runs = trainer._simulate(jobs, "imitation: gait search")
    scores = {gait: float(np.mean([t.distance for j, t in runs if j.controller == gait])) for gait in cfg.gaits}
    best = max(cfg.gaits, key=lambda g: scores[g])
    ranked = sorted(scores.items(), key=lambda kv: -kv[1])
    trainer.log.event(0, "demonstrator", f"{best} ({scores[best]:.2f} m at {height:g} cm over {len(starts)} "
                      "episodes; next: " + ", ".join(f"{g} {d:.2f}" for g, d in ranked[1:4]) + ")")
    return best


def demonstrations(trainer: Trainer, demonstrator: str) -> list[Demonstrations]:
    """Every design's demonstrations held by the run (its data chunks), labelled by ``demonstrator``."""
    steps = trainer.config.imitation.steps
    out = []
    for design, chunks in trainer.data.items():
        episodes = [(c.states[i].numpy(), c.heightmaps[i].numpy(), gait_labels(demonstrator, design,
                                                                                c.states[i].numpy(),
                                                                                c.heightmaps[i].numpy()))
                    for c in chunks for i in range(c.num_trajectories)]
        if episodes:
            out.append(Demonstrations.from_episodes(design, episodes, steps))
    return out


def run_iteration(trainer: Trainer) -> dict:
    """One imitation iteration (see the module docstring); returns the row it logs."""
    cfg = trainer.config.imitation
    trainer.iteration += 1
    t0 = time.perf_counter()
    trainer.log.phase(trainer.iteration, "demonstrations")
    base = trainer.iteration * DRAWS_PER_ITERATION
    draws = [draw_seed("train", trainer.config.seed, base + k) for k in range(cfg.episodes)]
    starts = trainer._jobs("", lambda _: [e for h in cfg.heights_cm for e in trainer._envs_at(h)], cfg.episodes,
                           cfg.steps, trainer.designs, draws)
    jobs = [dataclasses.replace(job, controller=f"noisy:{cfg.noise[k % len(cfg.noise)]}:{trainer.demonstrator}")
            for k, job in enumerate(starts)]
    runs = trainer._simulate(jobs, f"it {trainer.iteration} demonstrations")
    trainer.add_data(runs, f"iter{trainer.iteration:03d}")
    demo_distance = float(np.mean([t.distance for _, t in runs]))
    t_data = time.perf_counter()
    trainer.log.phase(trainer.iteration, "imitation")
    generator = torch.Generator().manual_seed(trainer.config.seed * 1000 + trainer.iteration)
    fit = clone(trainer.policy, demonstrations(trainer, trainer.demonstrator), cfg.clone, generator)
    t_policy = time.perf_counter()
    latest = trainer.export_latest()
    trainer.log.phase(trainer.iteration, "eval")
    distances, _ = trainer.evaluate(latest)
    distance = float(np.mean(list(distances.values())))
    trainer._keep_if_best(latest, trainer.curriculum.progress, distance)
    t_eval = time.perf_counter()
    nan = float("nan")
    row = {
        "iteration": trainer.iteration, "model_val_loss": nan, "model_val_loss_before": nan, "model_best_step": nan,
        "imagined_reward": nan, "action_std": nan, "validation_reward": nan, "lr": cfg.clone.lr,
        "lr_reverts": 0, "nonfinite_steps": 0, "eval_distance": distance,
        "curriculum_level": trainer.curriculum.level,
        "curriculum_height_cm": trainer.curriculum.level * trainer.config.curriculum.step_cm,
        "curriculum_progress": trainer.curriculum.progress, "curriculum_rose": "",
        "data_transitions": trainer.data_transitions,
        "imitation_loss": fit["loss_mean_last10"], "imitation_loss_first": fit["loss_first"],
        "demonstration_distance": demo_distance,
        "seconds_model": 0.0, "seconds_policy": t_policy - t_data, "seconds_eval": t_eval - t_policy,
        "seconds_data": t_data - t0, "seconds_total": t_eval - t0,
        **{f"eval_distance_{d}": v for d, v in distances.items()},
    }
    trainer.log.iteration(row)
    trainer.save_state()
    return row
