"""Joining a Ray cluster: a local one started with this machine's cores, or one that already runs.

``address`` is what ``--ray`` / ``--address`` take: ``None`` or ``"local"`` starts a private local instance (so a
laptop needs no set-up), ``"auto"`` joins the cluster that ``ray start --head`` runs on this machine, and
``ray://HOST:10001`` or ``HOST:6379`` joins a remote one. Workers are told where this modbot lives
(``PYTHONPATH``), so a worker imports the same code as the process that sends it work, not whatever modbot its
node happens to have installed; on a cluster of several machines that path must exist on every node (a shared
file system, as for a sweep's folder).
"""

from __future__ import annotations

import os

from modbot.cores import usable_cores
from modbot.paths import PACKAGE_ROOT


class RayMissingError(ValueError):
    """Ray is an optional dependency: a clear one-line error, not an ImportError traceback."""


def import_ray():
    try:
        import ray
    except ImportError as err:
        raise RayMissingError("Ray is not installed; install it with `pip install -e \".[ray]\"` "
                              "(or `pip install ray`)") from err
    return ray


def worker_env() -> dict:
    """The runtime environment of every worker: this checkout's modbot first on the path, one torch thread."""
    path = os.pathsep.join(p for p in (str(PACKAGE_ROOT), os.environ.get("PYTHONPATH", "")) if p)
    return {"env_vars": {"PYTHONPATH": path, "OMP_NUM_THREADS": "1"}}


def connect(address: str | None = None, num_cpus: int | None = None):
    """Join (or start) the cluster once per process and return the ``ray`` module. A process that already called
    ``ray.init`` (a test's cluster, a user's own script) keeps its connection."""
    ray = import_ray()
    if ray.is_initialized():
        return ray
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage report to the network from a lab machine
    local = address in (None, "local")
    if local:
        # Ray's memory monitor kills its newest tasks once the whole machine is near full, whoever fills it: on a
        # shared workstation that is a trial killed for another user's job. A trial's memory is small and bounded
        # (its run's data); the kernel's own OOM killer still stands behind it.
        os.environ.setdefault("RAY_memory_monitor_refresh_ms", "0")
    kwargs = {"num_cpus": num_cpus or usable_cores()} if local else {}
    ray.init(address="local" if local else address, include_dashboard=False, log_to_driver=False,
             runtime_env=worker_env(), **kwargs)
    return ray


def cluster_cpus() -> int:
    """CPUs the connected cluster has, over all its nodes."""
    ray = import_ray()
    return max(1, int(ray.cluster_resources().get("CPU", 1)))
