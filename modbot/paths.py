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
