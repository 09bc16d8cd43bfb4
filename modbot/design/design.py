"""A robot design as a graph: one body node with six ports, each port holding a leg, a wheel or nothing.

Two interchangeable forms:
- the compact port string, six letters for ports 1..6 (``l`` leg, ``w`` wheel, ``n`` empty), e.g. ``lwllwl``;
- a JSON document ``{"name": ..., "ports": {"1": "leg", "2": "wheel", ...}, "description": ...}``
  where omitted ports are empty.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from modbot import files
from modbot.design.catalog import CATALOG

ModuleType = Literal["leg", "wheel"]
MODULE_TYPES: tuple[str, ...] = ("leg", "wheel")
NODE_TYPES: tuple[str, ...] = ("body", "leg", "wheel")
NUM_PORTS = 6
LETTER_TO_TYPE = {"l": "leg", "w": "wheel", "n": None}
TYPE_TO_LETTER = {"leg": "l", "wheel": "w", None: "n"}
SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")
MAX_JSON_BYTES = 64 * 1024  # a design is a few hundred bytes; anything far larger is not one


class DesignError(ValueError):
    """A design that cannot be built; the message names the field, the problem and what is allowed."""


@dataclass(frozen=True)
class Node:
    """A graph node: the body (port 0) or the module on one port."""

    index: int
    type: str
    port: int

    @property
    def label(self) -> str:
        return "body" if self.type == "body" else f"port{self.port}_{self.type}"


@dataclass(frozen=True)
class Design:
    """An immutable design. ``ports[i]`` is the module type on port i+1, or None when empty."""

    ports: tuple[str | None, ...]
    name: str = ""
    description: str = ""

    def __post_init__(self) -> None:
        if len(self.ports) != NUM_PORTS:
            raise DesignError(f"ports: expected {NUM_PORTS} entries (ports 1..6), got {len(self.ports)}")
        for i, kind in enumerate(self.ports):
            if kind is not None and kind not in MODULE_TYPES:
                raise DesignError(f"ports.{i + 1}: unknown module type {kind!r}; allowed: leg, wheel, or empty")
        if all(kind is None for kind in self.ports):
            raise DesignError("ports: a design needs at least one leg or wheel; all six ports are empty")
        if self.name:
            check_name(self.name)

    # --- compact string -------------------------------------------------------------------------------------
    @classmethod
    def from_string(cls, text: str, name: str = "") -> Design:
        letters = text.strip().lower()
        if len(letters) != NUM_PORTS:
            raise DesignError(
                f"port string {text!r}: expected {NUM_PORTS} letters (ports 1..6), got {len(letters)}; "
                "use l (leg), w (wheel), n (empty), e.g. lwllwl")
        bad = [(i + 1, c) for i, c in enumerate(letters) if c not in LETTER_TO_TYPE]
        if bad:
            port, char = bad[0]
            raise DesignError(f"port string {text!r}: port {port} has {char!r}; allowed letters: l, w, n")
        return cls(tuple(LETTER_TO_TYPE[c] for c in letters), name=name or letters)

    def to_string(self) -> str:
        return "".join(TYPE_TO_LETTER[k] for k in self.ports)

    # --- JSON -----------------------------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: object, source: str = "design") -> Design:
        if not isinstance(data, dict):
            raise DesignError(f"{source}: expected a JSON object with a 'ports' field, got {type(data).__name__}")
        unknown = set(data) - {"name", "ports", "description"}
        if unknown:
            raise DesignError(f"{source}: unknown field(s) {sorted(unknown)}; allowed: name, ports, description")
        if "ports" not in data:
            raise DesignError(f"{source}: missing field 'ports' (an object mapping port number 1..6 to leg/wheel)")
        raw = data["ports"]
        if isinstance(raw, str):
            return cls.from_string(raw, name=str(data.get("name", "")))
        if not isinstance(raw, dict):
            raise DesignError(f"{source}.ports: expected an object like {{\"1\": \"leg\"}} or a port string")
        ports: list[str | None] = [None] * NUM_PORTS
        seen: set[int] = set()
        for key, kind in raw.items():
            try:
                port = int(key)
            except (TypeError, ValueError):
                raise DesignError(f"{source}.ports: key {key!r} is not a port number; allowed: 1..6") from None
            if not 1 <= port <= NUM_PORTS:
                raise DesignError(f"{source}.ports: port {port} out of range; allowed: 1..6")
            if port in seen:
                raise DesignError(f"{source}.ports: port {port} given twice")
            seen.add(port)
            if kind in (None, "none", "empty"):
                continue
            if kind not in MODULE_TYPES:
                raise DesignError(f"{source}.ports.{port}: unknown module type {kind!r}; allowed: leg, wheel, empty")
            ports[port - 1] = kind
        return cls(tuple(ports), name=str(data.get("name", "")), description=str(data.get("description", "")))

    @classmethod
    def from_json(cls, text: str, source: str = "design") -> Design:
        # json.loads rejects duplicate keys silently (last wins); the hook catches duplicate ports.
        def no_duplicates(pairs: list[tuple[str, object]]) -> dict:
            keys = [k for k, _ in pairs]
            for k in keys:
                if keys.count(k) > 1:
                    label = f"port {k}" if k.isdigit() else f"field {k!r}"
                    raise DesignError(f"{source}: {label} given twice")
            return dict(pairs)

        if len(text) > MAX_JSON_BYTES:
            raise DesignError(f"{source}: more than {MAX_JSON_BYTES} characters, too long for a design (a few "
                              "hundred characters of name, ports and description)")
        try:
            data = json.loads(text, object_pairs_hook=no_duplicates)
        except json.JSONDecodeError as err:
            raise DesignError(f"{source}: malformed JSON at line {err.lineno}, column {err.colno}: {err.msg}") from None
        except RecursionError:  # e.g. [[[[...]]]] nested deeper than Python's parser goes
            raise DesignError(f"{source}: JSON nested too deeply; a design is one object of name, ports and "
                              "description") from None
        return cls.from_dict(data, source)

    def to_dict(self) -> dict:
        out: dict = {"name": self.name or self.to_string()}
        if self.description:
            out["description"] = self.description
        out["ports"] = {str(i + 1): kind for i, kind in enumerate(self.ports) if kind is not None}
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2) + "\n"

    @classmethod
    def load(cls, path: str | Path) -> Design:
        path = Path(path)
        try:
            text = files.read_text(path, MAX_JSON_BYTES + 1)  # no more than a design can need, whatever the file holds
        except OSError as err:
            raise DesignError(f"{path}: cannot read design file ({err.strerror})") from None
        except UnicodeDecodeError:
            raise DesignError(f"{path}: not a UTF-8 text file") from None
        return cls.from_json(text, source=str(path))

    def save(self, path: str | Path) -> None:
        files.write_text(path, self.to_json())

    # --- graph ----------------------------------------------------------------------------------------------
    @property
    def nodes(self) -> tuple[Node, ...]:
        """Body first, then the filled ports in order 1..6."""
        out = [Node(0, "body", 0)]
        for i, kind in enumerate(self.ports):
            if kind is not None:
                out.append(Node(len(out), kind, i + 1))
        return tuple(out)

    @property
    def edges(self) -> tuple[tuple[int, int], ...]:
        """(body node, limb node) pairs: each limb connects to the body through its port."""
        return tuple((0, n.index) for n in self.nodes[1:])

    @property
    def modules(self) -> tuple[Node, ...]:
        return self.nodes[1:]

    @property
    def num_joints(self) -> int:
        return sum(len(CATALOG.module(n.type).joints) for n in self.modules)

    def with_port(self, port: int, kind: str | None) -> Design:
        """A copy with one port changed (raises DesignError if the result is invalid)."""
        if not 1 <= port <= NUM_PORTS:
            raise DesignError(f"port {port} out of range; allowed: 1..6")
        ports = list(self.ports)
        ports[port - 1] = kind
        return Design(tuple(ports), name="", description="")

    def mirrored(self) -> Design:
        """Left-right mirror image (port i swapped with its twin)."""
        ports = tuple(self.ports[CATALOG.body.ports[i].mirror - 1] for i in range(NUM_PORTS))
        return Design(ports)

    def __str__(self) -> str:
        return self.name or self.to_string()


def check_name(name: str) -> str:
    """Names become file names: letters, digits, '_' and '-', starting with a letter or digit, at most 64."""
    if not SAFE_NAME.match(name):
        raise DesignError(
            f"name {name!r} is not a safe file name; allowed: letters, digits, '_' and '-' "
            "(starting with a letter or digit, at most 64 characters)")
    return name
