"""The MBRL loop of the paper's Algorithm 1, over several designs and terrains at once.

    random spline data on flat ground
    repeat: fit the modular model on all data → optimise the policy through T-step model rollouts
            → evaluate in simulation, maybe raise the terrain curriculum → collect on-policy data

Each phase is one small piece (``ModelTrainer``, ``PolicyOptimizer``, ``run_jobs``); this module only wires them,
keeps the data and start states, logs, and checkpoints after every iteration so ``resume`` loses at most the
iteration in progress.

Beyond the paper: a final re-evaluation of the best iterations that picks ``policy-best.pt`` (``select_top``, at
``select_height_cm``): each iteration's own eval is too few episodes to rank policies by. Broad training
(``designs_per_iteration``): each iteration simulates and optimises the policy on a fresh draw of the training
designs only, so a recipe of 54 designs costs per iteration what one of three does. Fresh terrain
(``terrain_draw: iteration``): each iteration's episodes run on new instances of every terrain × level, drawn
from the training block of ``modbot.terrain.draws`` (the selection from the selection block), never from the
seeds an evaluation draws.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import yaml

from modbot import files
from modbot.design.design import Design
from modbot.design.library import resolve_all
from modbot.learn import (
    DynamicsConfig,
    ModelTrainer,
    ModularDynamics,
    ModularPolicy,
    NonFiniteLossError,
    PolicyConfig,
    PolicyOptimizer,
    StartStates,
    TrajectoryData,
)
from modbot.learn.frames import YAW, face_forward, turn_to_heading
from modbot.learn.policy import geometric_mean_std
from modbot.control.parallel import EpisodeJob, WorkerPool
from modbot.control.ray_pool import RayPool, make_pool
from modbot.sim.rollout import Trajectory
from modbot.learn.height_grid import TorchHeightGrid
from modbot.terrain import make_terrain
from modbot.terrain.draws import draw_seed
from modbot.learn.policy_file import (
    CheckpointError,
    atomic_save,
    build_model,
    build_policy,
    check_run_state,
    load_chunk,
    load_policy_file,
    policy_file,
    safe_load,
)
from modbot.train.config import ConfigError, TrainConfig
from modbot.train import imitation
from modbot.train.curriculum import Curriculum
from modbot.train.environment import environment_changes, write_environment
from modbot.train.run_log import RESUMED_WITH_TIME, RunLog

RUN_STATE = "run-state.pt"
LATEST_POLICY = "policy-latest.pt"
BEST_POLICY = "policy-best.pt"
FINAL_POLICY = "policy.pt"
POLICY_DIR = "policies"
SELECTION = "selection.json"


@dataclass(frozen=True)
class Env:
    """One terrain instance at one curriculum level; ``index`` is its place in the run's list of environments
    (start states name it), ``seed`` lays it out (``make_terrain``)."""

    terrain: str
    height_cm: float
    index: int
    seed: int = 0


def drawn_designs(designs: list[Design], per_iteration: int | None, seed: int, iteration: int) -> list[Design]:
    """The designs iteration ``iteration`` (1, 2, ...) simulates and optimises the policy on: all of them, or
    ``per_iteration`` taken in turn from a fresh permutation of all per pass, so that every design comes up equally
    often (once per pass) and the draw of an iteration depends on the seed and the iteration only (a resumed run
    draws what an uninterrupted one does)."""
    if per_iteration is None or per_iteration >= len(designs):
        return list(designs)
    n, start = len(designs), (iteration - 1) * per_iteration
    picked: list[int] = []
    position = start
    while len(picked) < per_iteration:
        epoch, offset = divmod(position, n)
        order = np.random.default_rng([seed, epoch, 7]).permutation(n)
        take = [int(i) for i in order[offset:offset + per_iteration - len(picked)] if int(i) not in picked]
        picked += take
        position = (epoch + 1) * n
    return [designs[i] for i in picked]


class Trainer:
    def __init__(self, config: TrainConfig, run_dir: str | Path, resume: bool = False, progress: bool = True,
                 ray: str | None = None):
        """``ray``: simulate in Ray actors on that cluster (an address, or ``"local"``) instead of a process pool of
        ``config.workers``; the figures are the same, so it is not part of the config."""
        self.config = config
        self.ray = ray
        self.run_dir = Path(run_dir)
        self.progress = progress
        torch.set_num_threads(config.torch_threads)
        torch.manual_seed(config.seed)  # before any network is built: the run is reproducible from its config
        self.designs: list[Design] = resolve_all(config.designs)
        if config.designs_per_iteration is not None and config.designs_per_iteration > len(self.designs):
            raise ConfigError(f"config: designs_per_iteration {config.designs_per_iteration} exceeds the "
                              f"{len(self.designs)} training designs")
        self.active: list[Design] = list(self.designs)  # this iteration's draw (all designs unless drawing)
        self.curriculum = Curriculum(config.curriculum, [d.to_string() for d in self.designs])
        self.model = ModularDynamics(config.dynamics)
        self.policy = ModularPolicy(config.policy)
        self.model_trainer = ModelTrainer(self.model, config.model)
        self.data: dict[str, list[TrajectoryData]] = {d.to_string(): [] for d in self.designs}
        self.chunks: list[str] = []
        self._unlisted: list[str] = []  # pruned chunks whose files go after the next save_state
        self.starts: dict[str, list[tuple[np.ndarray, int]]] = {d.to_string(): [] for d in self.designs}
        self.policy_opt_state: dict | None = None
        self.best: tuple[int, float] | None = None  # (curriculum progress, eval distance) of policy-best.pt
        self.iteration = 0
        self.demonstrator: str | None = None  # the gait imitation clones (imitation.enabled), once searched
        self.rng = np.random.default_rng(config.seed)
        self._envs: dict[tuple[str, float, int], Env] = {}
        self._env_list: list[Env] = []
        self._grids: dict[int, TorchHeightGrid] = {}  # built when policy optimisation first needs them
        self._pool: WorkerPool | RayPool | None = None
        self.log = RunLog(self.run_dir, config.iterations, progress)
        if resume:
            self._resume()
        else:
            self._start_fresh()

    # --- set-up -------------------------------------------------------------------------------------------------
    def _start_fresh(self) -> None:
        if (self.run_dir / RUN_STATE).exists():
            raise FileExistsError(f"{self.run_dir} already holds a run; use --resume {self.run_dir} to continue it")
        data = None
        if self.config.init_checkpoint:
            # Read before anything is written: a missing or unreadable checkpoint leaves no half-made run.
            data = load_policy_file(Path(self.config.init_checkpoint))
            # The networks trained are the checkpoint's: the saved config must describe those, not the defaults
            # (else a resumed run or a reader of config.yaml would build other networks).
            # A run that asks for a heading-observing policy gets the checkpoint's, widened (``observing_heading``).
            policy_config = PolicyConfig.model_validate(data["policy"]["config"])
            if self.config.policy.observe_heading:
                policy_config = policy_config.model_copy(update={"observe_heading": True})
            update = {"policy": policy_config}
            if data.get("model") is not None:
                update["dynamics"] = DynamicsConfig.model_validate(data["model"]["config"])
            self.config = self.config.model_copy(update=update)
            if self.config.init_curriculum:
                self._start_curriculum_at(data.get("curriculum"))
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.config.dump(self.run_dir / "config.yaml")
        write_environment(self.run_dir, self.config.seed)
        if data is not None:
            self.policy = build_policy(data["policy"], self.config.init_checkpoint)
            if self.config.policy.observe_heading:
                self.policy = self.policy.observing_heading()
            if data.get("model") is not None:
                self.model = build_model(data["model"], self.config.init_checkpoint)
                self.model_trainer = ModelTrainer(self.model, self.config.model)

    def _start_curriculum_at(self, recorded: dict | None) -> None:
        """Every design at the lowest level the checkpoint's own designs reached (a new design has no level of its
        own there), capped at this run's top level."""
        levels = (recorded or {}).get("levels") or {}
        if not levels:
            raise ValueError(f"init_curriculum: {self.config.init_checkpoint} records no curriculum levels")
        start = min(min(int(v) for v in levels.values()), self.curriculum.max_level)
        self.curriculum.levels = {d: start for d in self.curriculum.designs}

    @property
    def data_transitions(self) -> int:
        """Simulated transitions held as model data, over all designs."""
        return sum(c.num_trajectories * c.horizon for chunks in self.data.values() for c in chunks)

    @property
    def drawing_terrain(self) -> bool:
        return self.config.terrain_draw != "fixed"

    def terrain_seed(self) -> int:
        """The seed of this iteration's training instances: the run seed's fixed instance, or this iteration's draw
        from the training block."""
        if not self.drawing_terrain:
            return self.config.seed
        return draw_seed("train", self.config.seed, self.iteration)

    def env(self, terrain: str, height_cm: float, seed: int | None = None) -> Env:
        """The instance of ``terrain`` at ``height_cm`` laid out by ``seed`` (default: this iteration's training
        instance). Height 0 of every terrain is the same flat ground: one shared environment (laid out, featureless,
        by the run seed)."""
        seed = self.terrain_seed() if seed is None else int(seed)
        key = ("flat", 0.0, 0) if height_cm == 0 else (terrain, float(height_cm), seed)
        if key not in self._envs:
            self._envs[key] = Env(key[0], key[1], len(self._env_list), self.config.seed if height_cm == 0 else seed)
            self._env_list.append(self._envs[key])
        return self._envs[key]

    def _grid(self, index: int) -> TorchHeightGrid:
        if index not in self._grids:
            e = self._env_list[index]
            self._grids[index] = TorchHeightGrid(make_terrain(e.terrain, e.height_cm, e.seed).grid)
        return self._grids[index]

    def current_envs(self, design: str) -> list[Env]:
        """Every training terrain at every curriculum level ``design`` has reached."""
        envs = {e for h in self.curriculum.heights(design) for e in self._envs_at(h)}
        return sorted(envs, key=lambda e: e.index)

    def _top_envs(self, design: str) -> list[Env]:
        """Every training terrain at ``design``'s top curriculum level (flat ground once, at level 0)."""
        return self._envs_at(self.curriculum.top_height(design))

    def _envs_at(self, height_cm: float) -> list[Env]:
        envs = {self.env(t, height_cm) for t in self.config.terrains}
        return sorted(envs, key=lambda e: e.index)

    # --- data -----------------------------------------------------------------------------------------------------
    def _jobs(self, controller: str, envs_of: Callable[[str], list[Env]], episodes: int, steps: int,
              designs: list[Design] | None = None, draws: list[int] | None = None) -> list[EpisodeJob]:
        """``episodes`` episodes of every design (default: this iteration's designs) on each of its
        ``envs_of(design)``; with ``draws``, episode k on the instance of seed ``draws[k]`` of each env's terrain
        and height instead."""
        jobs = []
        for design in self.active if designs is None else designs:
            for env in envs_of(design.to_string()):
                for k in range(episodes):
                    on = env if draws is None else self.env(env.terrain, env.height_cm, draws[k])
                    jobs.append(EpisodeJob(design=design.to_string(), terrain=on.terrain, height_cm=on.height_cm,
                                           controller=controller, seed=int(self.rng.integers(2**31)), steps=steps,
                                           terrain_seed=on.seed, sim=self.config.sim))
        return jobs

    def _simulate(self, jobs: list[EpisodeJob], desc: str) -> list[tuple[EpisodeJob, Trajectory]]:
        if self._pool is None:
            self._pool = make_pool(self.config.workers, self.ray)
        return list(zip(jobs, self._pool.run(jobs, progress=self.progress, desc=desc)))

    def add_data(self, runs: list[tuple[EpisodeJob, Trajectory]], tag: str) -> None:
        """Group equal-length trajectories per design into chunks; store each chunk once, atomically."""
        groups: dict[tuple[str, int], list[Trajectory]] = {}
        for _, traj in runs:
            if traj.steps >= 2:
                groups.setdefault((traj.design, traj.steps), []).append(traj)
        for (design, steps), trajs in groups.items():
            chunk = TrajectoryData(design, np.stack([t.states for t in trajs]), np.stack([t.actions for t in trajs]),
                                   np.stack([t.heightmaps for t in trajs]))
            name = f"data/{tag}-{design}-{steps}.pt"
            atomic_save({"design": design, "states": chunk.states, "actions": chunk.actions,
                         "heightmaps": chunk.heightmaps}, self.run_dir / name)
            self.chunks.append(name)
            self.data[design].append(chunk)
        self._add_starts(runs)
        self._prune_data()

    def _prune_data(self) -> None:
        """Drop the oldest chunks while the run holds more than ``data.max_transitions``, keeping each design's
        newest chunk. Their files go once the run state no longer lists them (``save_state``): a run stopped in
        between resumes from the state that still does."""
        cap = self.config.data.max_transitions
        if cap is None:
            return
        dropped = 0
        for name in list(self.chunks):
            if self.data_transitions <= cap:
                break
            design = self._chunk_design(name)
            if len(self.data[design]) <= 1:
                continue
            chunk = self.data[design].pop(0)  # a design's chunks are in the order self.chunks lists them
            self.chunks.remove(name)
            self._unlisted.append(name)
            dropped += chunk.num_trajectories * chunk.horizon
        if dropped:
            self.log.event(self.iteration, "data_pruned", f"dropped the oldest {dropped} transitions "
                           f"(data.max_transitions {cap}); {self.data_transitions} kept")

    def _chunk_design(self, name: str) -> str:
        """The design of chunk ``data/TAG-DESIGN-STEPS.pt``."""
        return Path(name).stem.rsplit("-", 2)[1]

    def _add_starts(self, runs: list[tuple[EpisodeJob, Trajectory]]) -> None:
        """Keep simulated states (with their terrain) as policy-optimisation start states, newest first."""
        per_design = self.config.data.start_states_per_design
        for job, traj in runs:
            if job.controller.startswith(("planned:", "noisy:")) or job.controller == "tripod":
                continue  # exploration, baseline and demonstrations are data; the policy starts where it really goes
            env = self.env(job.terrain, job.height_cm, job.terrain_seed)
            # Random spline commands soon tumble the robot into poses no policy should start from: take only
            # their first, near-nominal states; the policy's own runs are sampled along their whole length.
            span = min(len(traj.states), 6) if job.controller.startswith("spline") else len(traj.states)
            picks = self.rng.integers(0, span, size=min(8, span))
            self.starts[traj.design] = [(traj.states[i], env.index) for i in picks] + self.starts[traj.design]
            del self.starts[traj.design][per_design:]

    def collect_initial(self) -> None:
        cfg = self.config.data
        jobs = self._jobs(f"spline:{cfg.spline_scale}", lambda _: [self.env("flat", 0.0)], cfg.initial_episodes,
                          cfg.initial_steps, designs=self.designs)
        self.add_data(self._simulate(jobs, "random data"), "initial")

    # --- phases ---------------------------------------------------------------------------------------------------
    def fit_model(self) -> dict:
        steps = self.config.model_steps_first if self.iteration == 1 else self.config.model.steps
        datasets = [chunk for chunks in self.data.values() for chunk in chunks]
        bar = self.log.bar(steps, f"it {self.iteration} model")
        try:
            result = self.model_trainer.fit(datasets, steps=steps, callback=lambda s: bar.update())
        except NonFiniteLossError as err:  # the fit put the model back at its last good weights
            self.log.event(self.iteration, "model_nonfinite", str(err))
            return {"best_val": float("nan")}
        finally:
            bar.close()
        if result["best_val"] is None:
            return {"best_val": None}
        # the loss before the fit is last iteration's model on this fit's held-out trajectories (the newest data
        # among them); a best step at the end of the fit says the step budget, not the data, limited the model
        return {"best_val": float(result["best_val"]), "val_before": float(result["val_loss"][0][1]),
                "best_step": float(result["best_step"])}

    def policy_start_states(self) -> list[StartStates]:
        """Each of this iteration's designs' pool of simulated start states, turned as ``config.data`` asks, for
        policy optimisation."""
        starts = []
        for design in self.active:
            pool = self.starts[design.to_string()]
            states = torch.as_tensor(np.stack([s for s, _ in pool]), dtype=torch.float32)
            if self.config.data.face_forward:
                states = face_forward(states)
            if self.config.data.start_yaw_spread > 0:
                spread = self.config.data.start_yaw_spread
                turn = torch.as_tensor(self.rng.uniform(-spread, spread, size=len(states)), dtype=states.dtype)
                states = turn_to_heading(states, states[:, YAW] + turn)
            env = torch.as_tensor([e for _, e in pool], dtype=torch.long)
            starts.append(StartStates(design, states, env))
        return starts

    def policy_optimizer(self) -> PolicyOptimizer:
        """This iteration's policy optimiser: its start states, the model and the Adam state carried over from the
        last iteration."""
        starts = self.policy_start_states()
        if self.drawing_terrain:
            # only the instances the start states lie on, renumbered: the rest of the run's draws are dropped
            used = sorted({int(i) for s in starts for i in s.env.tolist()})
            renumber = torch.full((len(self._env_list),), -1, dtype=torch.long)
            renumber[used] = torch.arange(len(used))
            starts = [dataclasses.replace(s, env=renumber[s.env]) for s in starts]
            self._grids = {i: self._grid(i) for i in used}
            fns = [self._grids[i].sample for i in used]
        else:
            fns = [self._grid(i).sample for i in range(len(self._env_list))]
        config = self.config.policy_opt
        opt = PolicyOptimizer(self.policy, self.model, starts, fns, config, self.config.reward,
                              noise=config.obs_noise)
        if self.policy_opt_state is not None:
            opt.optimizer.load_state_dict(self.policy_opt_state)
            for group in opt.optimizer.param_groups:
                group["lr"] = opt.lr
        return opt

    def optimise_policy(self) -> PolicyOptimizer:
        opt = self.policy_optimizer()
        bar = self.log.bar(self.config.policy_steps, f"it {self.iteration} policy")

        names = [d.to_string() for d in self.active]

        def on_step(stats: dict) -> None:
            stats = {**stats, "lr_after": opt.lr,  # the step's own "lr" is the one it was taken with
                     **{f"reward_{n}": r for n, r in zip(names, stats["design_rewards"])}}
            bar.update()
            bar.set_postfix(reward=f"{stats['reward']:.3f}", lr=f"{stats['lr']:.1e}")
            self.log.policy_step(self.iteration, stats)

        before = {k: v.detach().clone() for k, v in self.policy.state_dict().items()}
        try:
            opt.run(self.config.policy_steps, callback=on_step)
            self.policy_opt_state = opt.optimizer.state_dict()
        except NonFiniteLossError as err:
            # the optimiser has gone back to its last validated weights; should those not be finite either, the
            # iteration ends with the policy it began with. Adam's moments went through the diverging steps: the
            # next iteration starts them afresh.
            if not all(torch.isfinite(p).all() for p in self.policy.parameters()):
                self.policy.load_state_dict(before)
                kept = "the policy this iteration started from"
            else:
                kept = "its last validated weights"
            self.policy_opt_state = None
            self.log.event(self.iteration, "policy_nonfinite", f"{err}; the policy is back at {kept}")
        bar.close()
        return opt

    def evaluate(self, policy_path: Path) -> tuple[dict[str, float], list[tuple[EpisodeJob, Trajectory]]]:
        """Deterministic policy runs on each design's top curriculum level of every terrain: mean distance per
        design."""
        jobs = self._jobs(str(policy_path), self._top_envs, self.config.eval_episodes, self.config.eval_steps)
        runs = self._simulate(jobs, f"it {self.iteration} eval")
        return self._distance_per_design(runs, self.active), runs

    def _distance_per_design(self, runs: list[tuple[EpisodeJob, Trajectory]],
                             designs: list[Design] | None = None) -> dict[str, float]:
        return {d.to_string(): float(np.mean([t.distance for _, t in runs if t.design == d.to_string()]))
                for d in (self.designs if designs is None else designs)}

    def collect_on_policy(self, policy_path: Path) -> list[tuple[EpisodeJob, Trajectory]]:
        cfg = self.config.data
        envs = self.current_envs
        jobs = self._jobs(str(policy_path), envs, cfg.policy_episodes, cfg.policy_steps)
        jobs += self._jobs(f"planned:{cfg.action_noise}:{policy_path}", envs, cfg.noisy_episodes, cfg.policy_steps)
        jobs += self._jobs("tripod", envs, cfg.tripod_episodes, cfg.policy_steps)
        return self._simulate(jobs, f"it {self.iteration} data") if jobs else []

    # --- the loop -------------------------------------------------------------------------------------------------
    def export_policy(self, path: Path, extra: dict | None = None) -> None:
        atomic_save(policy_file(self.policy, self.model, self.config.model_dump(mode="json"),
                                [d.to_string() for d in self.designs], list(self.config.terrains),
                                {"iteration": self.iteration, "curriculum": self.curriculum.state_dict(),
                                 **({"demonstrator": self.demonstrator} if self.demonstrator else {}),
                                 **(extra or {})}), path)

    def export_latest(self) -> Path:
        """This iteration's policy as ``policy-latest.pt`` (and a copy in ``policies/`` for the final selection)."""
        latest = self.run_dir / LATEST_POLICY
        self.export_policy(latest)
        if self.config.select_top:
            (self.run_dir / POLICY_DIR).mkdir(exist_ok=True)
            files.copy_file(latest, self._iteration_policy(self.iteration))
        return latest

    def _keep_if_best(self, policy_path: Path, progress: int, distance: float) -> None:
        """BPTT through a learned model can regress from one iteration to the next: keep the policy with the best
        eval distance on the hardest curriculum levels reached as ``policy-best.pt``."""
        if self.best is None or (progress, distance) > self.best:
            self.best = (progress, distance)
            files.copy_file(policy_path, self.run_dir / BEST_POLICY)

    def run_iteration(self) -> dict:
        if self.config.imitation.enabled:
            return imitation.run_iteration(self)
        self.iteration += 1
        self.active = drawn_designs(self.designs, self.config.designs_per_iteration, self.config.seed,
                                    self.iteration)
        t0 = time.perf_counter()
        self.log.phase(self.iteration, "model")
        model_result = self.fit_model()
        t_model = time.perf_counter()
        self.log.phase(self.iteration, "policy")
        opt = self.optimise_policy()
        t_policy = time.perf_counter()
        latest = self.export_latest()
        self.log.phase(self.iteration, "eval")
        distances, eval_runs = self.evaluate(latest)
        level_before, progress_before = self.curriculum.level, self.curriculum.progress
        heights_before = {d: self.curriculum.top_height(d) for d in distances}
        distance = float(np.mean(list(distances.values())))
        self._keep_if_best(latest, progress_before, distance)
        rose = (self.curriculum.update(distances) if self.config.designs_per_iteration is None
                else self.curriculum.update_together(distances))
        t_eval = time.perf_counter()
        self.log.phase(self.iteration, "data")
        new = self.collect_on_policy(latest)
        self.add_data(eval_runs + new, f"iter{self.iteration:03d}")
        t_data = time.perf_counter()
        self.active = list(self.designs)
        summary = opt.summary()
        recent = opt.history[-20:]
        row = {
            "iteration": self.iteration,
            **{column: float("nan") if model_result.get(key) is None else model_result[key]
               for column, key in (("model_val_loss", "best_val"), ("model_val_loss_before", "val_before"),
                                   ("model_best_step", "best_step"))},
            "imagined_reward": float(np.mean([h["reward"] for h in recent])) if recent else float("nan"),
            # the entropy bonus is there to keep this above policy.min_std (the paper: exploration for climbing)
            "action_std": geometric_mean_std(float(np.mean([h["entropy"] for h in recent])))
            if recent else float("nan"),
            "validation_reward": float(summary["validation"]) if summary["validation"] is not None else float("nan"),
            "lr": summary["lr"], "lr_reverts": summary["reverts"], "nonfinite_steps": summary["nonfinite"],
            "eval_distance": distance,
            "curriculum_level": level_before, "curriculum_height_cm": level_before * self.config.curriculum.step_cm,
            "curriculum_progress": progress_before, "curriculum_rose": " ".join(rose),
            "data_transitions": self.data_transitions,
            "seconds_model": t_model - t0, "seconds_policy": t_policy - t_model, "seconds_eval": t_eval - t_policy,
            "seconds_data": t_data - t_eval, "seconds_total": t_data - t0,
            **({"designs_drawn": " ".join(distances)} if self.config.designs_per_iteration is not None else {}),
            **{f"eval_distance_{d}": v for d, v in distances.items()},
            **{f"curriculum_height_cm_{d}": h for d, h in heights_before.items()},
        }
        self.log.iteration(row)
        self.save_state()
        return row

    def run(self) -> Path:
        try:
            if self.config.imitation.enabled and self.demonstrator is None:
                self.log.phase(0, "gait search")
                self.demonstrator = imitation.choose_demonstrator(self)
                self.save_state()
            elif not self.config.imitation.enabled and self.iteration == 0 and not self.chunks:
                self.log.phase(0, "random data")
                self.collect_initial()
                self.save_state()
            while self.iteration < self.config.iterations:
                self.run_iteration()
            self.select_best()
        except BaseException as err:  # progress.json must not go on saying "running" (readers poll it)
            stopped = isinstance(err, (KeyboardInterrupt, SystemExit))
            self.log.stopped("stopped" if stopped else "failed",
                             f"{'stopped' if stopped else type(err).__name__} in iteration {self.iteration}; "
                             f"--resume {self.run_dir} goes on from iteration {self._saved_iteration()}")
            raise
        finally:
            if self._pool is not None:
                self._pool.close()
                self._pool = None
        final = self.run_dir / FINAL_POLICY
        self.export_policy(final)
        self.log.finish(final)
        return final

    def _saved_iteration(self) -> int:
        try:
            return int(safe_load(self.run_dir / RUN_STATE)["iteration"]) + 1
        except (CheckpointError, KeyError, TypeError, ValueError):
            return 1

    def _iteration_policy(self, iteration: int) -> Path:
        return self.run_dir / POLICY_DIR / f"iter{iteration:03d}.pt"

    def select_best(self) -> dict | None:
        """Re-evaluate the ``select_top`` best iterations and keep the winner as ``policy-best.pt``.

        Each iteration's eval is a few episodes of a policy whose distance varies a lot from start to start, so the
        best single eval picks lucky policies about as often as good ones. The front-runners are run again, from the
        same ``select_episodes`` starts each, on every training terrain at the final curriculum level (or at
        ``select_height_cm``: a policy picked on flat ground can lose half its distance on 2 cm features; given
        several heights, e.g. Table 1's 2 and 10 cm, the winner has the best mean over all of them).
        """
        k = self.config.select_top
        if not k:
            return None
        ranked = sorted(self.log.rows, key=lambda r: (r.get("curriculum_progress", r["curriculum_level"]),
                                                      r["eval_distance"]), reverse=True)
        candidates = [r for r in ranked if self._iteration_policy(int(r["iteration"])).exists()][:k]
        if not candidates:
            return None
        self.log.phase(self.iteration, "select")
        height = self.config.select_height_cm
        fixed = [height] if isinstance(height, float) else height
        envs_of = self._top_envs if fixed is None else (lambda _: [e for h in fixed for e in self._envs_at(h)])
        designs = self.selection_designs()
        draws = ([draw_seed("select", self.config.seed, k) for k in range(self.config.select_episodes)]
                 if self.drawing_terrain else None)
        starts = self._jobs("", envs_of, self.config.select_episodes, self.config.eval_steps, designs, draws)
        results = []
        for row in candidates:
            path = self._iteration_policy(int(row["iteration"]))
            jobs = [dataclasses.replace(j, controller=str(path)) for j in starts]
            runs = self._simulate(jobs, f"select: iteration {row['iteration']}")
            per_design = self._distance_per_design(runs, designs)
            result = {"iteration": int(row["iteration"]), "first_eval": float(row["eval_distance"])}
            if fixed is not None and len(fixed) > 1:  # heights count alike, though flat ground is one terrain
                per_height = {str(h): float(np.mean(list(self._distance_per_design(
                    [(j, t) for j, t in runs if j.height_cm == h], designs).values()))) for h in fixed}
                result.update(distance=float(np.mean(list(per_height.values()))), per_height=per_height)
            else:
                result["distance"] = float(np.mean(list(per_design.values())))
            results.append({**result, "per_design": per_design})
        winner = max(results, key=lambda r: r["distance"])
        files.copy_file(self._iteration_policy(winner["iteration"]), self.run_dir / BEST_POLICY)
        heights = {d.to_string(): self.curriculum.top_height(d.to_string()) if fixed is None else height
                   for d in designs}
        selection = {"height_cm": heights, "episodes": self.config.select_episodes,
                     "winner": winner["iteration"], "candidates": results}
        files.write_text(self.run_dir / SELECTION, json.dumps(selection, indent=1))
        self.log.event(self.iteration, "select_best",
                       f"iteration {winner['iteration']}: {winner['distance']:.2f} m over {len(starts)} episodes "
                       f"(its first eval {winner['first_eval']:.2f} m; {len(results)} candidates)")
        return selection

    def selection_designs(self) -> list[Design]:
        """The designs the final selection re-runs candidates on: all the training designs, or
        ``select_design_draw`` of them drawn once from the run seed (always training designs: no held-out design
        enters the selection)."""
        k = self.config.select_design_draw
        if k is None or k >= len(self.designs):
            return list(self.designs)
        picked = sorted(np.random.default_rng([self.config.seed, 11]).choice(len(self.designs), k, replace=False))
        return [self.designs[int(i)] for i in picked]

    # --- checkpointing --------------------------------------------------------------------------------------------
    def save_state(self) -> None:
        atomic_save({
            "iteration": self.iteration,
            "policy": self.policy.to_checkpoint(),
            "model": self.model.to_checkpoint(),
            "policy_opt": self.policy_opt_state,
            "curriculum": self.curriculum.state_dict(),
            "best": list(self.best) if self.best is not None else None,
            "chunks": list(self.chunks),
            "starts": {d: {"states": torch.as_tensor(np.stack([s for s, _ in v])) if v else torch.zeros(0),
                           "env": [e for _, e in v]} for d, v in self.starts.items()},
            "envs": [[e.terrain, e.height_cm, e.seed] for e in self._env_list],
            "rng": {"numpy": self.rng.bit_generator.state, "torch": torch.get_rng_state()},
            # the model fits go on from their Adam moments and minibatch draws: without them a resumed run's next
            # fit differs from an uninterrupted one's
            "model_trainer": self.model_trainer.state_dict(),
            "config": self.config.model_dump(mode="json"),  # what config.yaml must hold to resume
            "log": self.log.state_dict(),
            "demonstrator": self.demonstrator,
        }, self.run_dir / RUN_STATE)
        for name in self._unlisted:
            (self.run_dir / name).unlink(missing_ok=True)
        self._unlisted = []

    def _record_resume_overrides(self) -> None:
        """A resumed run given new ``iterations`` / ``select_*`` keeps its config.yaml true to what it now does."""
        saved_path = self.run_dir / "config.yaml"
        saved = yaml.safe_load(saved_path.read_text()) if saved_path.exists() else {}
        now = self.config.model_dump(mode="json")
        changed = [k for k in now if saved.get(k) != now[k]]
        if changed:
            self.config.dump(saved_path)
            self.log.event(self.iteration, "config_changed",
                           ", ".join(f"{k}: {saved.get(k)!r} -> {now[k]!r}" for k in changed))

    def _resume(self) -> None:
        path = self.run_dir / RUN_STATE
        if not path.exists():
            raise FileNotFoundError(f"--resume {self.run_dir}: no {RUN_STATE} there (nothing to resume)")
        state = check_run_state(safe_load(path), path)
        self.iteration = int(state["iteration"])
        self.policy = build_policy(state["policy"], path)
        if state.get("ensemble"):
            raise ConfigError(f"--resume {self.run_dir}: the run trains a model ensemble, an option this version "
                              "no longer has")
        self.model = build_model(state["model"], path)
        self.model_trainer = ModelTrainer(self.model, self.config.model)
        if state.get("model_trainer") is not None:
            self.model_trainer.load_state_dict(state["model_trainer"])
        self.policy_opt_state = state["policy_opt"]
        self.demonstrator = state.get("demonstrator")
        self.curriculum.load_state_dict(state["curriculum"])
        self.best = tuple(state["best"]) if state["best"] is not None else None
        if self.best is not None and "levels" not in state["curriculum"]:  # saved as one level for all designs
            self.best = (self.best[0] * len(self.designs), self.best[1])
        for entry in state["envs"]:  # [terrain, height] in run states written before terrain draws
            terrain, height = entry[0], entry[1]
            self.env(terrain, height, entry[2] if len(entry) > 2 else self.config.seed)
        self.chunks = []
        for name in state["chunks"]:
            chunk = load_chunk(self.run_dir / name)
            if chunk["design"] not in self.data:
                raise CheckpointError(f"data chunk {self.run_dir / name}: design {chunk['design']!r} is not one of "
                                      f"the run's ({', '.join(self.data)})")
            try:
                data = TrajectoryData(chunk["design"], chunk["states"], chunk["actions"], chunk["heightmaps"])
            except (TypeError, ValueError) as err:
                raise CheckpointError(f"data chunk {self.run_dir / name}: {err}") from None
            self.data[chunk["design"]].append(data)
            self.chunks.append(name)
        for design, saved in state["starts"].items():
            self.starts[design] = [(s.numpy(), int(e)) for s, e in zip(saved["states"], saved["env"])]
        self.rng.bit_generator.state = state["rng"]["numpy"]
        torch.set_rng_state(state["rng"]["torch"])
        self.log.load_state_dict(state["log"], self.iteration)
        kept = f", {self.log.elapsed():.0f} s {RESUMED_WITH_TIME}" if self.log.elapsed_kept else ""
        self.log.event(self.iteration, "resumed", f"from iteration {self.iteration}{kept}")
        changes = environment_changes(self.run_dir, self.config.seed)
        if changes:  # the rest of the run is no longer what an uninterrupted run would have computed
            self.log.event(self.iteration, "environment_changed", "; ".join(changes))
        self._record_resume_overrides()
