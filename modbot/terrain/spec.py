"""Terrain specifications: the JSON files in ``terrains/`` that say what a terrain type looks like.

A spec fixes the layout (where features start, how long treads are, how wide the world is); the feature height
is not part of it because the curriculum raises it level by level (see ``geometry.make_terrain``). Parameters a
type does not use must be left out, so a file never carries settings that silently do nothing.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from modbot import files, paths

TerrainType = Literal["flat", "stairs", "curbs", "staggered", "curb"]

# Which optional geometry fields each type needs; every other optional field must be absent.
TYPE_FIELDS: dict[str, tuple[str, ...]] = {
    "flat": (),
    "stairs": ("tread", "steps"),
    "curbs": ("length", "period"),
    "staggered": ("tread", "steps", "stagger"),
    "curb": (),
}
OPTIONAL_FIELDS = ("tread", "steps", "length", "period", "stagger")
# The grid is rasterised at 2 cm (``geometry.GRID_RESOLUTION``): a bound on its area bounds its memory (2 million
# cells, 16 MB as float64) before anything is allocated; the shipped terrains are 16 m x 6 m (96 m², 240 000 cells).
MAX_AREA_M2 = 800.0
MAX_SIDE_M = 400.0


class TerrainError(ValueError):
    """A terrain that cannot be loaded or built; the message names the field, the problem and what is allowed."""


class TerrainSpec(BaseModel):
    """The layout of one terrain type; feature heights come from the curriculum level, not from here."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    name: str = Field(min_length=1, description="Terrain name (defaults to the file name without .json).")
    type: TerrainType = Field(description="Layout family: flat, stairs, curbs, staggered or "
                                                 "curb (one step up at start_x to the end, a roadside curb).")
    description: str = Field("", description="Why these dimensions suit the robot.")
    x_min: float = Field(-2.0, description="Back edge of the terrain along world x, m (the robot starts at x=0).")
    length_x: float = Field(16.0, gt=0, le=MAX_SIDE_M,
                            description="Total extent of the terrain along x from x_min, m.")
    width: float = Field(6.0, gt=0, le=MAX_SIDE_M,
                         description="Extent along y, centred on y=0, m; features span all of it.")
    start_x: float = Field(1.0, description="World x where the first feature (riser or curb) begins, m.")
    height_jitter: float = Field(
        0.5, ge=0, le=1, description="Each feature height is uniform in [(1-jitter)*H, H], H the level height; 0-1.")
    start_jitter: float = Field(
        0.0, ge=0, description="Drawn instances only (the fresh terrain draws of training and evaluation, "
        "modbot.terrain.draws): the features start a uniform [0, start_jitter] m further ahead than start_x, so "
        "the first riser meets the gait at another phase; fixed instances (the paper's protocol) keep start_x, m.")
    tread: float | None = Field(None, gt=0, description="Stairs/staggered: run between risers on one side, m.")
    steps: int | None = Field(None, ge=1, le=10_000,
                              description="Stairs/staggered: number of risers; the last runs to the end.")
    length: float | None = Field(None, gt=0, description="Curbs: block length along x, m.")
    period: float | None = Field(None, gt=0, description="Curbs: distance between the fronts of successive blocks, m.")
    stagger: float | None = Field(None, ge=0, description="Staggered: how far the right half (y<0) lags the left, m.")

    @model_validator(mode="after")
    def _check_layout(self) -> TerrainSpec:
        needed = TYPE_FIELDS[self.type]
        if self.length_x * self.width > MAX_AREA_M2:
            raise ValueError(f"fields 'length_x' x 'width' = {self.length_x:g} m x {self.width:g} m = "
                             f"{self.length_x * self.width:g} m² exceeds the {MAX_AREA_M2:g} m² a terrain grid may "
                             "cover (2 cm cells)")
        for field in OPTIONAL_FIELDS:
            given = getattr(self, field) is not None
            if field in needed and not given:
                raise ValueError(f"field '{field}' is required for type '{self.type}' "
                                 f"({TerrainSpec.model_fields[field].description})")
            if field not in needed and given:
                allowed = ", ".join(needed) or "none"
                raise ValueError(f"field '{field}' is not used by type '{self.type}'; "
                                 f"its geometry fields are: {allowed}")
        if not self.x_min <= self.start_x < self.x_max:
            raise ValueError(f"field 'start_x' = {self.start_x} must lie in [x_min, x_min + length_x) "
                             f"= [{self.x_min}, {self.x_max})")
        if self.start_x + self.start_jitter >= self.x_max:
            raise ValueError(f"field 'start_jitter' = {self.start_jitter} moves the first feature past the terrain's "
                             f"end (start_x {self.start_x} + start_jitter must stay below {self.x_max})")
        if self.period is not None and self.length is not None and self.period <= self.length:
            raise ValueError(f"field 'period' = {self.period} must exceed 'length' = {self.length}, "
                             "or the curbs merge into one block")
        if self.stagger is not None and self.tread is not None and self.stagger >= self.tread:
            raise ValueError(f"field 'stagger' = {self.stagger} must be less than 'tread' = {self.tread}")
        return self

    @property
    def x_max(self) -> float:
        return self.x_min + self.length_x


def available_terrains(directory: Path | None = None) -> dict[str, Path]:
    """Terrain names (file stems) to their JSON files, shipped and user-added alike."""
    directory = directory or paths.terrains_dir()
    return {p.stem: p for p in sorted(directory.glob("*.json"))}


def load_terrain_spec(name_or_path: str | Path, directory: Path | None = None) -> TerrainSpec:
    """Load a spec by name (a file in ``terrains/``) or by path to a JSON file."""
    if isinstance(name_or_path, Path) or str(name_or_path).endswith(".json") or "/" in str(name_or_path):
        path = Path(name_or_path)
    else:
        named = available_terrains(directory)
        if name_or_path not in named:
            where = directory or paths.terrains_dir()
            raise TerrainError(f"unknown terrain {name_or_path!r}; available in {where}: "
                               f"{', '.join(named) or 'none'}")
        path = named[name_or_path]
    try:
        text = files.read_text(path)
    except OSError as err:
        raise TerrainError(f"{path}: cannot read terrain file ({err.strerror})") from None
    except UnicodeDecodeError:
        raise TerrainError(f"{path}: not a UTF-8 text file") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise TerrainError(f"{path}: malformed JSON at line {err.lineno}, column {err.colno}: {err.msg}") from None
    if not isinstance(data, dict):
        raise TerrainError(f"{path}: expected a JSON object of terrain fields, got {type(data).__name__}")
    data.setdefault("name", path.stem)
    return parse_terrain_spec(data, source=str(path))


def parse_terrain_spec(data: dict, source: str = "terrain spec") -> TerrainSpec:
    """Validate a dict into a spec, turning pydantic's report into one readable ``TerrainError``."""
    try:
        return TerrainSpec.model_validate(data)
    except ValidationError as err:
        raise TerrainError(f"{source}: " + "; ".join(_describe(e) for e in err.errors())) from None


def _describe(error: dict) -> str:
    field = ".".join(str(part) for part in error["loc"])
    kind, msg = error["type"], error["msg"]
    if kind == "extra_forbidden":
        return f"unknown field '{field}'; allowed fields: {', '.join(TerrainSpec.model_fields)}"
    if kind == "missing":
        return f"missing field '{field}' ({TerrainSpec.model_fields[field].description})"
    if kind == "value_error":  # from _check_layout: the message already names its field
        return msg.removeprefix("Value error, ")
    return f"field '{field}': {msg} (got {error['input']!r})"
