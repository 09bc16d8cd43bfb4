"""The software and hardware a run was trained on, recorded beside its config.

A seed repeats a run bit for bit only in the same environment: the same commit, config and initial data
(identical bytes) gave an iteration-1 model validation loss of 0.3328425 in one session and 0.3373492 in a later
one (docs/results.md, Session 35). A thousand Adam steps carry a last-bit difference in the CPU's float kernels
into a different model, so two runs of one config compare as two draws unless this record matches.
"""

from __future__ import annotations

import json
import platform
from importlib import metadata
from pathlib import Path

import torch

from modbot import __version__

ENVIRONMENT = "environment.json"
PACKAGES = ("torch", "numpy", "pybullet", "pydantic")


def _cpu_model() -> str:
    """The processor's model name (Linux reports it in /proc/cpuinfo; elsewhere what ``platform`` knows)."""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or "unknown"


def _package_version(name: str) -> str:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "not installed"


def current_environment(seed: int) -> dict[str, str | int]:
    """What this process computes with: package versions, the CPU and the vector instructions torch uses."""
    return {
        "modbot": __version__,
        "seed": seed,
        "python": platform.python_version(),
        **{name: _package_version(name) for name in PACKAGES},
        "cpu": _cpu_model(),
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "torch_threads": torch.get_num_threads(),
        "platform": platform.platform(),
    }


def write_environment(run_dir: Path, seed: int) -> None:
    (run_dir / ENVIRONMENT).write_text(json.dumps(current_environment(seed), indent=1) + "\n")


def environment_changes(run_dir: Path, seed: int) -> list[str]:
    """``key: recorded -> now`` for each entry of the run's record that this process differs in (none recorded:
    nothing to compare, so no change reported)."""
    path = run_dir / ENVIRONMENT
    if not path.exists():
        return []
    recorded = json.loads(path.read_text())
    now = current_environment(seed)
    return [f"{k}: {recorded.get(k)!r} -> {v!r}" for k, v in now.items() if recorded.get(k) != v]
