"""Episodes on Ray: one simulator-holding actor per CPU of the cluster, a drop-in for ``WorkerPool``.

Each actor is a long-lived process that runs ``run_batch`` exactly as a pool worker does (the same groups of jobs,
one simulator per design × terrain and batch slot, reused; torch on one thread), so a trajectory does not depend
on which actor ran it, nor on whether Ray or the process pool ran it: ``RayPool(...).run(jobs)`` returns what
``WorkerPool(...).run(jobs)`` returns. The actors may live on other machines of a cluster; a learned controller's
``.pt`` path must then be readable there too (a shared file system).
"""

from __future__ import annotations

from tqdm import tqdm

from modbot.control.parallel import EpisodeJob, group_jobs, run_batch
from modbot.control.ray_cluster import cluster_cpus, connect
from modbot.sim.rollout import Trajectory


class SimulatorActor:
    """The body of one Ray actor (wrapped with ``ray.remote`` when a pool is made, so importing this module does
    not need Ray)."""

    def __init__(self):
        import torch

        torch.set_num_threads(1)

    def run(self, indices: list[int], jobs: list[EpisodeJob]) -> tuple[list[int], list[Trajectory]]:
        return indices, run_batch(jobs)


class RayPool:
    """``workers`` actors (default: one per CPU of the cluster) kept for the pool's life, like ``WorkerPool``."""

    def __init__(self, address: str | None = None, workers: int | None = None):
        self._ray = connect(address)
        from ray.util import ActorPool

        self.workers = workers or cluster_cpus()
        actor = self._ray.remote(num_cpus=1)(SimulatorActor)
        self._actors = [actor.remote() for _ in range(self.workers)]
        self._pool = ActorPool(self._actors)

    def run(self, jobs: list[EpisodeJob], progress: bool = True, desc: str = "episodes") -> list[Trajectory]:
        results: list[Trajectory | None] = [None] * len(jobs)
        with tqdm(total=len(jobs), desc=f"{desc} (ray)", disable=not progress, unit="ep", dynamic_ncols=True,
                  leave=False) as bar:
            groups = [(g, [jobs[i] for i in g]) for g in group_jobs(jobs)]
            for indices, trajectories in self._pool.map_unordered(lambda a, item: a.run.remote(*item), groups):
                for i, trajectory in zip(indices, trajectories):
                    results[i] = trajectory
                bar.update(len(indices))
        return results  # type: ignore[return-value]

    def close(self) -> None:
        for actor in self._actors:
            self._ray.kill(actor)
        self._actors = []

    def __enter__(self) -> RayPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def make_pool(workers: int | None = None, ray: str | None = None):
    """The process pool, or with ``ray`` (an address, or ``"local"``) a ``RayPool`` on that cluster."""
    if ray is not None:
        return RayPool(ray, workers)
    from modbot.control.parallel import WorkerPool

    return WorkerPool(workers)
