"""Many episodes across worker processes: each worker keeps one simulator per (design, terrain) and reuses it.

PyBullet clients are per process and stepping is CPU-bound, so processes (not threads) give the parallelism;
workers pin torch to one thread so that learned controllers don't fight each other for the cores. A worker
whose parent dies (``kill -9`` of a training run included) exits within a second instead of lingering. A reused
simulator rebuilds its world at every reset, so which worker runs which job, and after which others, does not change
any trajectory: results are the same for any number of workers.

Jobs of one design and learned controller (a planner's also on one terrain) go to a worker together, up to
``EPISODE_BATCH`` of them, and run side by side (``modbot.sim.rollout.run_episodes``): the policy computes their
actions in one batched call per control step, and a planning controller makes their plans in one batched model
rollout, which is most of what a learned controller costs at batch 1. The groups follow from the job list alone
(``group_jobs``), so they too are the same for any number of workers; a batch changes an episode only by float
rounding.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import threading
import time
from collections import OrderedDict
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field

from tqdm import tqdm

from modbot.control.registry import is_learned, make_batch_controller, plans_on_terrain
from modbot.cores import usable_cores
from modbot.design.design import Design
from modbot.sim.config import SimConfig
from modbot.sim.rollout import Trajectory, run_episodes


@dataclass(frozen=True)
class EpisodeJob:
    design: str  # port string
    terrain: str  # terrain name or spec path
    height_cm: float
    controller: str  # see modbot.control.registry.make_controller
    seed: int  # perturbation seed of the start state (and the controller's noise)
    steps: int = 200
    terrain_seed: int = 0
    perturb: bool = True
    blind: bool = False  # the controller sees level ground (modbot.sim.blindfold), not the terrain
    sim: SimConfig = field(default_factory=SimConfig)


_SIMULATORS: OrderedDict = OrderedDict()
_CONTROLLERS: dict = {}
EPISODE_BATCH = 8  # learned-controller episodes run side by side in one worker call, at most
SIMULATOR_MIB = 30  # what one PyBullet world takes (measured: 29 MiB for a design on flat ground or stairs)


def simulator_cap() -> int:
    """How many simulators a worker keeps, least recently used dropped first: fresh terrain draws (a new instance
    per training iteration or per evaluation episode) would otherwise leave one PyBullet world per draw behind.
    A batch needs one world per episode, and a training iteration cycles through every design × terrain level
    (the paper preset at 10 cm: 33 of them, in batches of 4); a cap below that rebuilds some worlds within an
    iteration (~35 ms each; drawn terrain rebuilds them every iteration anyway). The training process itself needs
    room beside its workers: a `paper` run that climbs gathers 1.2 million transitions, and its model fit then
    holds about 14 GB (measured at 13.6 GB when two workers at the earlier cap of half the machine, 5.1 GB each,
    took a 24 GB machine out of memory). So: a quarter of the machine's memory over one worker per core, between
    32 and 192 (100 worlds, 2.9 GB, per worker on 2 cores and 24 GB). The cap changes which worlds are rebuilt,
    never an episode: a reset restores the world as built."""
    try:
        memory = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 32
    return int(min(192, max(32, 0.25 * memory / usable_cores() / (SIMULATOR_MIB * 2**20))))


MAX_SIMULATORS = simulator_cap()


def _exit_with_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(0)


def _init_worker(parent: int) -> None:
    """``parent`` comes from the pool's owner: a worker still starting up when its owner dies must exit too."""
    import torch

    torch.set_num_threads(1)
    threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True).start()


def _sim_key(job: EpisodeJob) -> tuple:
    return (job.design, job.terrain, job.height_cm, job.terrain_seed, job.sim.model_dump_json())


def _batch_key(job: EpisodeJob) -> tuple:
    """What the jobs of one batch share: one design (one graph for the network), controller, episode length and
    simulator settings; with a planning controller also the terrain. A plain policy sees its terrain only through
    each episode's own heightmap, so its episodes on different terrains or draws run side by side."""
    common = (job.design, job.controller, job.steps, job.perturb, job.blind, job.sim.model_dump_json())
    return common + (_sim_key(job) if plans_on_terrain(job.controller) else ())


def group_jobs(jobs: list[EpisodeJob], size: int = EPISODE_BATCH) -> list[list[int]]:
    """Indices of ``jobs`` in the groups that run side by side (see ``_batch_key``), in job order, at most ``size``
    per group; a job of a controller without a network runs alone (nothing to batch)."""
    open_group: dict[tuple, list[int]] = {}
    groups: list[list[int]] = []
    for i, job in enumerate(jobs):
        key = _batch_key(job)
        group = open_group.get(key)
        if group is None or len(group) >= (size if is_learned(job.controller) else 1):
            group = open_group[key] = []
            groups.append(group)
        group.append(i)
    return groups


def _simulator(key: tuple, job: EpisodeJob, design: Design):
    from modbot.sim.simulator import Simulator
    from modbot.terrain import make_terrain

    sim = _SIMULATORS.get(key)
    if sim is None:
        while len(_SIMULATORS) >= MAX_SIMULATORS:
            old_key, old = _SIMULATORS.popitem(last=False)
            old.close()
            for ctl in [k for k in _CONTROLLERS if k[4] == old_key[0]]:
                del _CONTROLLERS[ctl]
        sim = _SIMULATORS[key] = Simulator(design, make_terrain(job.terrain, job.height_cm, job.terrain_seed),
                                           job.sim)
    else:
        _SIMULATORS.move_to_end(key)
    return sim


def run_batch(jobs: list[EpisodeJob]) -> list[Trajectory]:
    """Run jobs of one group (``group_jobs``) side by side in this process (one simulator each, reused across
    calls; one controller for all of them, reused while its checkpoint file is unchanged)."""
    job = jobs[0]
    if any(_batch_key(j) != _batch_key(job) for j in jobs):
        raise ValueError("run_batch: the jobs of a batch must share design, controller, episode length and "
                         "simulator settings (and, for a planning controller, the terrain)")
    design = Design.from_string(job.design)
    # Episode k needs a world of its own design × terrain: the k-th of that key in this batch, so that a key met
    # in several batches reuses the same few worlds.
    seen: dict[tuple, int] = {}
    sims = []
    for j in jobs:
        key = _sim_key(j)
        slot = seen[key] = seen.get(key, -1) + 1
        sims.append(_simulator((key, slot), j, design))
    # A checkpoint file may be rewritten between batches of jobs (training iterations): key on its mtime too.
    stamp = os.path.getmtime(job.controller.rsplit(":", 1)[-1]) if job.controller.endswith(".pt") else None
    terrain_key = _sim_key(job) if plans_on_terrain(job.controller) else None
    ctl_key = (job.design, job.controller, stamp, job.sim.control_dt, terrain_key, job.steps, len(jobs))
    controller = _CONTROLLERS.get(ctl_key)
    if controller is None:
        if len(_CONTROLLERS) > 64:
            _CONTROLLERS.clear()
        controller = _CONTROLLERS[ctl_key] = make_batch_controller(job.controller, design, len(jobs),
                                                                   job.sim.control_dt, terrain=sims[0].terrain,
                                                                   steps=job.steps)
    return run_episodes(sims, controller, job.steps, [j.seed for j in jobs], perturb=job.perturb, blind=job.blind)


def run_job(job: EpisodeJob) -> Trajectory:
    """Run one episode in this process, reusing its simulator and controller across jobs."""
    return run_batch([job])[0]


class WorkerPool:
    """Worker processes kept alive across many ``run_jobs`` calls (a training run), so each call skips the
    seconds that spawning workers and importing torch cost."""

    def __init__(self, workers: int | None = None):
        self.workers = workers or usable_cores()
        self._executor = ProcessPoolExecutor(self.workers, mp_context=mp.get_context("spawn"),
                                             initializer=_init_worker, initargs=(os.getpid(),)
                                             ) if self.workers > 1 else None

    def run(self, jobs: list[EpisodeJob], progress: bool = True, desc: str = "episodes") -> list[Trajectory]:
        bar = tqdm(total=len(jobs), desc=desc, disable=not progress, unit="ep", dynamic_ncols=True, leave=False)
        groups = group_jobs(jobs)
        try:
            if self._executor is None:
                return self._run_here(jobs, groups, bar)
            results: list[Trajectory | None] = [None] * len(jobs)
            futures = {self._executor.submit(run_batch, [jobs[i] for i in g]): g for g in groups}
            for future in as_completed(futures):
                for i, trajectory in zip(futures[future], future.result()):
                    results[i] = trajectory
                bar.update(len(futures[future]))
            return results  # type: ignore[return-value]
        finally:
            bar.close()

    @staticmethod
    def _run_here(jobs: list[EpisodeJob], groups: list[list[int]], bar: tqdm) -> list[Trajectory]:
        """Jobs in this process on one torch thread, as in a worker: a small policy batch gains nothing from a
        second thread, and on a machine busy with other work two threads fighting for a core are several times
        slower. The caller's thread count is restored afterwards."""
        import torch

        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            results: list[Trajectory | None] = [None] * len(jobs)
            for g in groups:
                for i, trajectory in zip(g, run_batch([jobs[i] for i in g])):
                    results[i] = trajectory
                bar.update(len(g))
            return results  # type: ignore[return-value]
        finally:
            torch.set_num_threads(threads)

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(cancel_futures=True)
            self._executor = None

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def run_jobs(jobs: list[EpisodeJob], workers: int | None = None, progress: bool = True,
             desc: str = "episodes") -> list[Trajectory]:
    """Run every job and return the trajectories in job order. ``workers=1`` runs in this process."""
    with WorkerPool(min(workers or usable_cores(), len(jobs)) or 1) as pool:
        return pool.run(jobs, progress, desc)
