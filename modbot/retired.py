"""Config fields that measurement rejected and the code no longer has.

Checkpoints and run directories written before a field was removed still carry it. Such a key is dropped when it
holds the value that meant "off" (what the code now always does); any other value is refused with a one-line
error, since the file was trained with a behaviour this code cannot reproduce.
"""

from __future__ import annotations

from typing import Any, ClassVar

from pydantic import BaseModel, model_validator


def drop_retired(data: Any, retired: dict[str, Any], where: str) -> Any:
    """``data`` (a config mapping, before validation) without the ``retired`` keys that hold their "off" value.

    ``retired`` maps each removed field to its "off" value; ``where`` names the config section in the error.
    A list and a tuple compare alike (YAML and JSON give lists).
    """
    if not isinstance(data, dict):
        return data
    kept = dict(data)
    for name, off in retired.items():
        if name not in kept:
            continue
        value = kept.pop(name)
        same = list(value) == list(off) if isinstance(value, (list, tuple)) and isinstance(off, (list, tuple)) \
            else value == off
        if not same:
            raise ValueError(f"{where}{name} = {value!r}: this option was removed (measured, not shipped) and only "
                             f"its off value {off!r} can be loaded")
    return kept


class RetiringModel(BaseModel):
    """A config whose ``RETIRED`` fields (name -> off value) are dropped on load by :func:`drop_retired`;
    ``SECTION`` (e.g. ``"policy_opt."``) prefixes the field name in the error."""

    RETIRED: ClassVar[dict[str, Any]] = {}
    SECTION: ClassVar[str] = ""

    @model_validator(mode="before")
    @classmethod
    def _drop_retired(cls, data: Any) -> Any:
        return drop_retired(data, cls.RETIRED, cls.SECTION)
