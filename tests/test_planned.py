"""The planned-noise controller's plan: the policy's deterministic rollout through the learned model."""

import numpy as np
import torch

from modbot.control.registry import make_controller
from modbot.design.design import Design
from modbot.learn.model_env import rollout
from modbot.paths import checkpoints_dir
from modbot.sim.config import SimConfig
from modbot.sim.simulator import Simulator
from modbot.terrain import make_terrain


def test_the_plan_is_the_models_deterministic_rollout():
    """The lean plan loop (the policy's fast path and the model, no rewards) gives the actions of
    ``model_env.rollout`` to float32 rounding: step 0 to 1e-4, and the 30 steps after it within 1e-2 (differences
    of rounding grow through the imagined dynamics); and without noise the controller plays that plan."""
    design = Design.from_string("lwllwl")
    path = checkpoints_dir() / "modbot-paper.pt"
    with Simulator(design, make_terrain("stairs", 10.0), SimConfig()) as sim:
        ctl = make_controller(f"planned:0.0:{path}", design, 1 / 12, terrain=sim.terrain, steps=30)
        state = sim.reset(seed=1)
        with torch.no_grad():
            s = ctl.graph.pack_state([torch.as_tensor(state, dtype=torch.float32)[None]])
            res = rollout(ctl.model, ctl.policy, ctl.graph, ctl.heightmap.sample, s, None, 30, deterministic=True,
                          keep_states=True)
        reference = np.stack([ctl.graph.unpack_action(a)[0][0].numpy() for a in res.actions])
        ctl.reset(1)
        played = np.stack([ctl.act(state) for _ in range(30)])
    assert played.shape == reference.shape == (30, len(sim.joints))
    assert np.abs(played[0] - reference[0]).max() < 1e-4
    assert np.abs(played - reference).max() < 1e-2
    assert np.abs(reference).max() > 0.05  # the policy does move: a plan of zeros would pass the checks above
