"""Where modbot finds its shipped data (designs, terrains, checkpoints).

The repository layout keeps them beside the package; ``MODBOT_HOME`` points elsewhere (e.g. a user's own
folder with the same three sub-folders).
"""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE_ROOT = Path(__file__).resolve().parent.parent


def home() -> Path:
    return Path(os.environ.get("MODBOT_HOME", PACKAGE_ROOT))


def designs_dir() -> Path:
    return home() / "designs"


def terrains_dir() -> Path:
    return home() / "terrains"


def checkpoints_dir() -> Path:
    return home() / "checkpoints"


def cache_dir(kind: str) -> Path:
    """This user's folder for files modbot derives and may reuse (``kind``: e.g. ``urdf``), created private
    (mode 0700): ``$MODBOT_CACHE``, else ``$XDG_CACHE_HOME/modbot``, else ``~/.cache/modbot``. A folder that exists
    but belongs to someone else is refused: files in it could be planted."""
    base = os.environ.get("MODBOT_CACHE") or Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "modbot"
    path = Path(base) / kind
    path.mkdir(parents=True, exist_ok=True, mode=0o700)
    if hasattr(os, "getuid") and path.stat().st_uid != os.getuid():
        raise PermissionError(f"cache folder {path}: owned by another user; set MODBOT_CACHE to a folder of yours")
    return path
