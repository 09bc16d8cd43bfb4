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
