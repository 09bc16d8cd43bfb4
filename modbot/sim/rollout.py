"""Running one controller on one simulator for an episode, and what an episode leaves behind."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from modbot.sim.blindfold import flat_heightmap
from modbot.sim.controller import BatchController, Controller, OneAtATime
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
                stop_on_flip: bool = True, blind: bool = False) -> Trajectory:
    """``blind``: the controller is handed :func:`modbot.sim.blindfold.flat_heightmap` instead of the terrain's
    (the trajectory still records the real heightmaps)."""
    return run_episodes([sim], OneAtATime([controller]), steps, [seed], perturb, stop_on_flip, blind)[0]


def run_episodes(sims: list[Simulator], controller: BatchController, steps: int, seeds: list[int],
                 perturb: bool = True, stop_on_flip: bool = True, blind: bool = False) -> list[Trajectory]:
    """Episodes side by side, one per simulator (the same design), stepped in lockstep so that ``controller``
    computes every episode's action in one call. Episode k starts from ``seeds[k]``; an episode that flips stops
    there (with ``stop_on_flip``) while the others go on, its row of the batch still fed its last state."""
    if len(sims) != len(seeds):
        raise ValueError(f"run_episodes: {len(sims)} simulators for {len(seeds)} seeds")
    n = len(sims)
    state = [sim.reset(seed=s, perturb=perturb) for sim, s in zip(sims, seeds)]
    controller.reset(list(seeds))
    heightmap = [sim.heightmap(x) for sim, x in zip(sims, state)]
    states = [[x] for x in state]
    heightmaps = [[h] for h in heightmap]
    actions: list[list[np.ndarray]] = [[] for _ in range(n)]
    torques: list[list[np.ndarray]] = [[] for _ in range(n)]
    flipped = [False] * n
    running = list(range(n))
    for _ in range(steps):
        if not running:
            break
        seen = [flat_heightmap(sim.terrain, x) for sim, x in zip(sims, state)] if blind else heightmap
        action = controller.act(np.stack(state), np.stack(seen))
        still = []
        for k in running:
            sim = sims[k]
            state[k] = sim.step(action[k])
            heightmap[k] = sim.heightmap(state[k])
            states[k].append(state[k])
            actions[k].append(np.clip(action[k], -1, 1))
            torques[k].append(sim.torques.copy())
            heightmaps[k].append(heightmap[k])
            if sim.flipped(state[k]):
                flipped[k] = True
                if stop_on_flip:
                    continue
            still.append(k)
        running = still
    out = []
    for k, sim in enumerate(sims):
        n_act = len(sim.joints)
        out.append(Trajectory(
            design=sim.design.to_string(), terrain=sim.terrain.key, height_cm=sim.terrain.height_cm, seed=seeds[k],
            states=np.asarray(states[k]), actions=np.asarray(actions[k]).reshape(-1, n_act),
            torques=np.asarray(torques[k]).reshape(-1, n_act),
            heightmaps=np.asarray(heightmaps[k], dtype=np.float32), flipped=flipped[k]))
    return out
