"""Where modbot finds its data: the shipped designs, terrains and checkpoints, and the user's own designs.

The repository layout keeps the shipped data beside the package; ``MODBOT_HOME`` points elsewhere (e.g. a copy
with the same three sub-folders). What a user saves (designs from the studio) lives apart, in the user folder:
``MODBOT_USER_DIR``, else ``$XDG_DATA_HOME/modbot`` (``~/.local/share/modbot``; ``%APPDATA%\\modbot`` on
Windows), so that nothing a user saves can change or shadow a shipped design.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

PACKAGE_ROOT = Path(__file__).resolve().parent.parent


def home() -> Path:
    return Path(os.environ.get("MODBOT_HOME", PACKAGE_ROOT))


def designs_dir() -> Path:
    """The shipped designs (read-only to the tools)."""
    return home() / "designs"


def terrains_dir() -> Path:
    return home() / "terrains"


def checkpoints_dir() -> Path:
    return home() / "checkpoints"


SHIPPED_POLICY = "modbot-wide.pt"
"""The policy the studio, ``modbot eval`` and the fine-tune preset use unless told otherwise: one named seed of the
``wide`` recipe, trained on 54 designs (docs/broad-training.md)."""
PAPER_POLICY = "modbot-paper.pt"
"""The paper's three-design reproduction: one named seed of the ``paper`` recipe."""


def shipped_policy() -> Path:
    return checkpoints_dir() / SHIPPED_POLICY


def default_policy_spec() -> str:
    """The shipped policy's path if the checkpoints folder has it, else the tripod baseline (``tripod``)."""
    path = shipped_policy()
    return str(path) if path.is_file() else "tripod"


def user_dir() -> Path:
    """The user's own folder (see the module docstring); not created until something is saved there."""
    if os.environ.get("MODBOT_USER_DIR"):
        return Path(os.environ["MODBOT_USER_DIR"])
    if sys.platform == "win32" and os.environ.get("APPDATA"):
        return Path(os.environ["APPDATA"]) / "modbot"
    base = os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share"
    return Path(base) / "modbot"


def user_designs_dir() -> Path:
    """Designs the user saved (from the studio): looked up after the shipped ones, never instead of them."""
    return user_dir() / "designs"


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
