"""Running one controller on one simulator for an episode, and what an episode leaves behind."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from modbot.sim.controller import Controller
from modbot.sim.layout import heading
from modbot.sim.simulator import Simulator


@dataclass
class Trajectory:
    """One episode. ``states[t]`` is the state before ``actions[t]``; ``torques[t]`` are the joint motors' torques
    (N·m) at the end of that control period; heightmaps are the terrain heights around each state (float32)."""

    design: str
    terrain: str
    height_cm: float
    seed: int
    states: np.ndarray  # (T+1, S)
    actions: np.ndarray  # (T, A)
    torques: np.ndarray  # (T, A)
    heightmaps: np.ndarray  # (T+1, 21, 21)
    flipped: bool

    @property
    def distance(self) -> float:
        """Forward (+x) distance the body travelled, m."""
        return float(self.states[-1, 0] - self.states[0, 0])

    @property
    def heading_error(self) -> float:
        """|yaw| of the body at the end, relative to +x (the direction distance is measured in), rad in [0, π]."""
        return abs(heading(self.states[-1]))

    @property
    def steps(self) -> int:
        return len(self.actions)


def run_episode(sim: Simulator, controller: Controller, steps: int, seed: int, perturb: bool = True,
                stop_on_flip: bool = True) -> Trajectory:
    state = sim.reset(seed=seed, perturb=perturb)
    controller.reset(seed)
    heightmap = sim.heightmap(state)
    states, actions, torques, heightmaps = [state], [], [], [heightmap]
    flipped = False
    for _ in range(steps):
        action = controller.act(state, heightmap)
        state = sim.step(action)
        heightmap = sim.heightmap(state)
        states.append(state)
        actions.append(np.clip(action, -1, 1))
        torques.append(sim.torques.copy())
        heightmaps.append(heightmap)
        if sim.flipped(state):
            flipped = True
            if stop_on_flip:
                break
    n_act = len(sim.joints)
    return Trajectory(
        design=sim.design.to_string(), terrain=sim.terrain.key, height_cm=sim.terrain.height_cm, seed=seed,
        states=np.asarray(states), actions=np.asarray(actions).reshape(-1, n_act),
        torques=np.asarray(torques).reshape(-1, n_act), heightmaps=np.asarray(heightmaps, dtype=np.float32),
        flipped=flipped)
