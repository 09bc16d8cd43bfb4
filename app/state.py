"""2. Pure design-editing state: no viser, no threads, no PyBullet.

``DesignEditor`` keeps a *draft* (the six ports as the user is editing them, possibly invalid: e.g. all empty)
and the *last valid design*, which is what the simulation runs. Every edit that changes the draft is recorded for
undo/redo; an edit that makes the draft invalid sets ``error`` (a human-readable validation message) and leaves
``design`` at the last valid one, so the robot stays runnable. Mirror mode applies a port edit to the port and
its left-right twin (``CATALOG.body.ports[i].mirror``).

Saving goes to the user's designs folder (``modbot.paths.user_designs_dir()``), never to the shipped ``designs/``:
``check_save_name`` enforces safe file names (``modbot.design.design.check_name``: no paths, no dots) and refuses
port strings, group names and shipped designs' names (``modbot.design.library.check_user_name``), and reports
whether the user already has a design of that name; ``save_design`` refuses to overwrite it unless
``overwrite=True`` (the UI asks first).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from modbot import paths
from modbot.design.catalog import CATALOG
from modbot.design.design import LETTER_TO_TYPE, NUM_PORTS, TYPE_TO_LETTER, Design, DesignError
from modbot.design.library import check_user_name

Ports = tuple  # tuple[str | None, ...] of length 6
MODULE_CHOICES = {"leg": "leg", "wheel": "wheel", "empty": None}


def mirror_port(port: int) -> int:
    return CATALOG.body.ports[port - 1].mirror


def ports_string(ports: Ports) -> str:
    return "".join(TYPE_TO_LETTER[k] for k in ports)


def validate(ports: Ports) -> tuple[Design | None, str | None]:
    """(design, None) if the ports make a valid design, else (None, the validation message)."""
    try:
        return Design(tuple(ports)), None
    except DesignError as err:
        return None, str(err)


@dataclass(frozen=True)
class Snapshot:
    ports: Ports
    name: str = ""


class DesignEditor:
    """Draft + last valid design + undo/redo history. Methods return True when the draft changed."""

    def __init__(self, design: Design, history_limit: int = 200):
        self.history_limit = history_limit
        self.mirror = False
        self._current = Snapshot(tuple(design.ports), design.name)
        self._design = design
        self._error: str | None = None
        self._undo: list[Snapshot] = []
        self._redo: list[Snapshot] = []

    # --- readings ---------------------------------------------------------------------------------------------
    @property
    def ports(self) -> Ports:
        """The draft, possibly invalid."""
        return self._current.ports

    @property
    def draft_string(self) -> str:
        return ports_string(self._current.ports)

    @property
    def design(self) -> Design:
        """The last valid design: what the simulation runs."""
        return self._design

    @property
    def error(self) -> str | None:
        """Why the draft is invalid, or None when the draft is the running design."""
        return self._error

    @property
    def valid(self) -> bool:
        return self._error is None

    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        return bool(self._redo)

    # --- edits ------------------------------------------------------------------------------------------------
    def set_port(self, port: int, module: str | None) -> bool:
        """Put ``module`` (leg, wheel, empty/None) on ``port`` (1..6), and on its twin in mirror mode."""
        if not isinstance(port, int) or not 1 <= port <= NUM_PORTS:
            raise DesignError(f"port {port!r} out of range; allowed: 1..6")
        kind = _module_kind(module)
        ports = list(self.ports)
        ports[port - 1] = kind
        if self.mirror:
            ports[mirror_port(port) - 1] = kind
        return self._apply(Snapshot(tuple(ports)))

    def load(self, design: Design) -> bool:
        """Replace the draft by a (valid) design, e.g. a shipped one."""
        return self._apply(Snapshot(tuple(design.ports), design.name))

    def load_string(self, text: str) -> bool:
        """A typed port string; a malformed string raises DesignError and changes nothing.

        A well-formed string with no limbs (``nnnnnn``) becomes an invalid draft like any other edit."""
        letters = str(text).strip().lower()
        if len(letters) != NUM_PORTS or any(c not in LETTER_TO_TYPE for c in letters):
            Design.from_string(letters)  # raises the library's message (length or bad letter)
        return self._apply(Snapshot(tuple(LETTER_TO_TYPE[c] for c in letters)))

    def mirror_all(self) -> bool:
        """Replace the draft by its left-right mirror image."""
        ports = tuple(self.ports[mirror_port(i + 1) - 1] for i in range(NUM_PORTS))
        return self._apply(Snapshot(ports))

    def undo(self) -> bool:
        if not self._undo:
            return False
        self._redo.append(self._current)
        self._set(self._undo.pop())
        return True

    def redo(self) -> bool:
        if not self._redo:
            return False
        self._undo.append(self._current)
        self._set(self._redo.pop())
        return True

    # --- internals --------------------------------------------------------------------------------------------
    def _apply(self, snap: Snapshot) -> bool:
        if snap.ports == self._current.ports and (not snap.name or snap.name == self._current.name):
            return False
        self._undo.append(self._current)
        del self._undo[:-self.history_limit]
        self._redo.clear()
        self._set(snap)
        return True

    def _set(self, snap: Snapshot) -> None:
        self._current = snap
        design, error = validate(snap.ports)
        self._error = error
        if design is not None:
            self._design = Design(design.ports, name=snap.name) if snap.name else design


def _module_kind(module: str | None) -> str | None:
    if module is None:
        return None
    key = str(module).strip().lower()
    if key in ("none", "n", ""):
        return None
    if key in ("l",):
        return "leg"
    if key in ("w",):
        return "wheel"
    if key not in MODULE_CHOICES:
        raise DesignError(f"module {module!r}: unknown; allowed: leg, wheel, empty")
    return MODULE_CHOICES[key]


# --- saving ---------------------------------------------------------------------------------------------------
class NeedsConfirmation(DesignError):
    """Saving would overwrite one of the user's own designs; ask the user, then save with ``overwrite=True``."""


def check_save_name(name: str, directory: Path | None = None) -> tuple[str, bool]:
    """(clean name, whether the user's ``NAME.json`` already exists); DesignError for names that cannot be a user
    design's: unsafe file names, port strings, group names and shipped designs' names
    (``modbot.design.library.check_user_name``)."""
    name = str(name).strip()
    if not name:
        raise DesignError("name: empty; type a name (letters, digits, '_' and '-')")
    if name.endswith(".json"):
        raise DesignError(f"name {name!r}: give the name without '.json'")
    check_user_name(name)
    directory = Path(directory or paths.user_designs_dir())
    return name, (directory / f"{name}.json").exists()


def save_design(design: Design, name: str, directory: Path | None = None, overwrite: bool = False,
                description: str = "") -> Path:
    """Write ``design`` as ``NAME.json`` in the user's designs folder (atomically); NeedsConfirmation if that file
    exists and not ``overwrite``. Shipped designs are never written."""
    name, exists = check_save_name(name, directory)
    directory = Path(directory or paths.user_designs_dir())
    path = directory / f"{name}.json"
    if exists and not overwrite:
        raise NeedsConfirmation(f"design {name!r} already exists in {directory}; confirm to overwrite it")
    Design(design.ports, name=name, description=description or design.description).save(path)
    return path
