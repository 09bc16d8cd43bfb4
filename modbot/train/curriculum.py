"""The terrain curriculum: start flat, raise feature heights by a fixed step once every design passes a distance
threshold on the hardest level so far, and keep every level reached in the mix to prevent forgetting."""

from __future__ import annotations

from dataclasses import dataclass, field

from modbot.train.config import CurriculumConfig


@dataclass
class Curriculum:
    config: CurriculumConfig
    level: int = 0  # index of the hardest level reached; level k has features of k × step_cm
    history: list[dict] = field(default_factory=list)

    @property
    def max_level(self) -> int:
        return int(self.config.max_cm // self.config.step_cm)

    @property
    def top_height(self) -> float:
        return self.level * self.config.step_cm

    def heights(self) -> list[float]:
        """Feature heights of every level reached, flat first: each batch samples all of them."""
        return [k * self.config.step_cm for k in range(self.level + 1)]

    def update(self, distances: dict[str, float]) -> bool:
        """Record the top level's eval distances per design; go up one level if all pass. Returns whether it rose."""
        passed = bool(distances) and all(d >= self.config.threshold_m for d in distances.values())
        rose = passed and self.level < self.max_level
        self.history.append({"level": self.level, "height_cm": self.top_height, "distances": dict(distances),
                             "rose": rose})
        if rose:
            self.level += 1
        return rose

    def state_dict(self) -> dict:
        return {"level": self.level, "history": list(self.history)}

    def load_state_dict(self, state: dict) -> None:
        self.level = int(state["level"])
        self.history = list(state["history"])
