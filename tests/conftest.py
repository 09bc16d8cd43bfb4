"""Fixtures shared by several test files. Every test sees an empty user folder of its own: nothing a test saves
reaches the real one, and no design a user saved on this machine changes what a test resolves."""

import pytest


@pytest.fixture(autouse=True)
def _own_user_folder(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("MODBOT_USER_DIR", str(tmp_path_factory.mktemp("user")))


@pytest.fixture(scope="session")
def ray_cluster():
    """One local Ray cluster of two CPUs for the whole test session (starting one costs seconds), whose workers
    import this checkout's modbot. Yields its address."""
    import os

    import ray

    from modbot.control.ray_cluster import worker_env

    # as modbot's own local clusters: a CI machine shared with other jobs must not have Ray kill a trial for them
    os.environ.setdefault("RAY_memory_monitor_refresh_ms", "0")
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, runtime_env=worker_env())
    try:
        yield ray.get_runtime_context().gcs_address
    finally:
        ray.shutdown()

