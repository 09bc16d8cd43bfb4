"""The software and hardware a run was trained on, recorded beside its config.

Two runs of one seed and config can repeat each other bit for bit only in the same environment: the same commit and
the same initial data (identical bytes) gave an iteration-1 model validation loss of 0.3328425 on one machine and
0.3373492 on a later one; over a thousand Adam steps a last-bit difference in a CPU float kernel becomes another
model. Where the records of two runs differ, they are two draws of the seed spread, not
a paired comparison.
"""

from __future__ import annotations

import hashlib
import json
import platform
from importlib import metadata
from pathlib import Path

import torch

import modbot
from modbot.cores import usable_cores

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


def machine() -> dict[str, str]:
    """What this process computes with: package versions, the CPU and the vector instructions torch uses. Benchmarks
    record it beside their figures, runs inside their environment record."""
    return {
        "python": platform.python_version(),
        **{name: _package_version(name) for name in PACKAGES},
        "cpu": _cpu_model(),
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "platform": platform.platform(),
    }


def source_digest(package: Path | None = None) -> str:
    """sha256 (first 16 hex digits) of the package's code and presets: its ``.py`` and ``.yaml`` files, paths
    and bytes. The version string stays the same from commit to commit; this tells whether two runs ran the same
    code, so a paired comparison can be checked rather than assumed."""
    root = package or Path(modbot.__file__).parent
    digest = hashlib.sha256()
    for path in sorted(p for p in root.rglob("*") if p.suffix in (".py", ".yaml") and p.is_file()):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


def bench_machine() -> dict[str, str | int]:
    """The machine a benchmark ran on: :func:`machine` and the cores this process may use, which a benchmark's
    figures (parallel speed-up, iteration time) depend on and a run's results do not."""
    return {**machine(), "cores": usable_cores()}


def current_environment(seed: int) -> dict[str, str | int]:
    """The machine, the modbot version and its source digest, the run's seed and the torch threads it trains
    with."""
    return {"modbot": modbot.__version__, "modbot_source": source_digest(), "seed": seed, **machine(),
            "torch_threads": torch.get_num_threads()}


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
