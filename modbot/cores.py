"""How many cores this process may compute on: the simulation pool's default size and a benchmark's record."""

from __future__ import annotations

import os


def usable_cores() -> int:
    """The cores this process may run on: its CPU affinity where the OS has one (Linux; a container or ``taskset``
    may allow fewer than the machine has), else every core."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1
