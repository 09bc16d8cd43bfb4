"""The terrain curriculum: start flat, raise feature heights by a fixed step once the designs pass a distance
threshold on the hardest level so far, and keep every level reached in the mix to prevent forgetting.

All designs move together, up when every one passes (the paper's text; with ``allowed_lagging`` k, once all but k
pass, so one design that lags cannot hold the others). Levels are stored per design, so that a run state keeps
which design reached what.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from modbot.train.config import CurriculumConfig


@dataclass
class Curriculum:
    config: CurriculumConfig
    designs: list[str]
    levels: dict[str, int] = field(default_factory=dict)  # level k has features of k × step_cm
    history: list[dict] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not self.designs:
            raise ValueError("a curriculum needs at least one design")
        if self.config.allowed_lagging >= len(self.designs):
            raise ValueError(f"curriculum.allowed_lagging ({self.config.allowed_lagging}) must be below the number "
                             f"of designs ({len(self.designs)}): otherwise the levels rise with no design passing")
        self.levels = {d: int(self.levels.get(d, 0)) for d in self.designs}

    @property
    def max_level(self) -> int:
        return int(self.config.max_cm // self.config.step_cm)

    @property
    def level(self) -> int:
        """The hardest level every design has reached."""
        return min(self.levels.values())

    @property
    def progress(self) -> int:
        """Levels climbed, summed over the designs: the order in which iterations' results can be compared."""
        return sum(self.levels.values())

    def top_height(self, design: str) -> float:
        return self.levels[design] * self.config.step_cm

    def heights(self, design: str) -> list[float]:
        """Feature heights of every level ``design`` reached, flat first: each batch samples all of them."""
        return [k * self.config.step_cm for k in range(self.levels[design] + 1)]

    def update(self, distances: dict[str, float]) -> list[str]:
        """Record each design's eval distance on its top level; raise the levels that passed. Returns the designs
        that went up."""
        missing = sorted(set(self.designs) - set(distances))
        if missing:
            raise ValueError(f"curriculum update: no eval distance for design {missing[0]}")
        passed = [d for d in self.designs if distances[d] >= self.config.threshold_m]
        passed = list(self.designs) if len(passed) >= len(self.designs) - self.config.allowed_lagging else []
        rose = [d for d in passed if self.levels[d] < self.max_level]
        self.history.append({"levels": dict(self.levels), "distances": {d: distances[d] for d in self.designs},
                             "rose": rose})
        for d in rose:
            self.levels[d] += 1
        return rose

    def update_together(self, distances: dict[str, float]) -> list[str]:
        """Broad training's rule: ``distances`` are of this iteration's draw of the designs only; when all of them
        but ``allowed_lagging`` pass, every design goes up (the levels stay one for all). Returns the designs that
        went up."""
        unknown = sorted(set(distances) - set(self.designs))
        if not distances or unknown:
            raise ValueError(f"curriculum update: {'no eval distance' if not distances else 'unknown design'} "
                             f"{unknown[0] if unknown else ''}".rstrip())
        passed = [d for d in distances if distances[d] >= self.config.threshold_m]
        together = len(passed) >= len(distances) - self.config.allowed_lagging
        rose = [d for d in self.designs if self.levels[d] < self.max_level] if together else []
        self.history.append({"levels": {d: self.levels[d] for d in distances}, "distances": dict(distances),
                             "rose": rose})
        for d in rose:
            self.levels[d] += 1
        return rose

    def state_dict(self) -> dict:
        return {"levels": dict(self.levels), "history": list(self.history)}

    def load_state_dict(self, state: dict) -> None:
        if "levels" in state:
            self.levels = {d: int(state["levels"][d]) for d in self.designs}
        else:  # run states written before levels were per design: one level for all
            self.levels = {d: int(state["level"]) for d in self.designs}
        self.history = list(state["history"])
