"""Episodes side by side: the grouping of jobs, the lockstep runner, and batched learned controllers that act as
the same controllers one episode at a time do (to float rounding)."""

from dataclasses import dataclass

import numpy as np
import pytest

from modbot.control.parallel import EPISODE_BATCH, EpisodeJob, group_jobs, run_batch, run_job, run_jobs
from modbot.control.registry import make_batch_controller, make_controller
from modbot.design.design import Design
from modbot.paths import checkpoints_dir
from modbot.sim.controller import OneAtATime
from modbot.sim.rollout import run_episodes
from modbot.sim.simulator import Simulator
from modbot.terrain import make_terrain

SHIPPED = checkpoints_dir() / "modbot-paper.pt"


def job(controller: str, seed: int, **kw) -> EpisodeJob:
    return EpisodeJob(**{"design": "lwllwl", "terrain": "stairs", "height_cm": 10.0, "controller": controller,
                         "seed": seed, "steps": 20, **kw})


def test_jobs_are_grouped_in_order_up_to_the_batch_size():
    ck, planned = str(SHIPPED), f"planned:0.3:{SHIPPED}"
    n = EPISODE_BATCH
    jobs = ([job(ck, s) for s in range(n + 1)] + [job(ck, 50, terrain="curbs"), job(ck, 51, design="wllllw")]
            + [job("tripod", 70), job("tripod", 71)]
            + [job(planned, 80), job(planned, 81, terrain="curbs"), job(planned, 82)])
    groups = group_jobs(jobs)
    assert groups[0] == list(range(n))  # the first full batch
    assert groups[1] == [n, n + 1]  # the rest, with an episode on other terrain: a plain policy needs no common one
    assert [n + 2] in groups  # another design: another graph
    assert [n + 3] in groups and [n + 4] in groups  # no network: one job each
    assert [n + 5, n + 7] in groups and [n + 6] in groups  # a planner imagines its terrain: one terrain a batch
    assert sorted(i for g in groups for i in g) == list(range(len(jobs)))


@dataclass
class _Terrain:
    key: str = "flat"
    height_cm: float = 0.0


class _FakeSim:
    """A simulator whose body moves 0.1 m per step and flips at step ``flip_at``."""

    def __init__(self, flip_at: int):
        self.flip_at, self.joints, self.terrain = flip_at, [0, 1], _Terrain()
        self.design = Design.from_string("lnnnnn")
        self.torques = np.zeros(2)

    def reset(self, seed, perturb=True):
        self.t, self.seed = 0, seed
        return np.array([0.0, float(seed)])

    def heightmap(self, state):
        return np.zeros((21, 21))

    def step(self, action):
        self.t += 1
        self.torques = np.full(2, float(self.t))
        return np.array([0.1 * self.t, float(self.seed)])

    def flipped(self, state):
        return self.t >= self.flip_at


class _Echo:
    """Acts with each row's seed, which the state carries: a batch row mixed up would show in the actions."""

    name = "echo"

    def reset(self, seed=None):
        pass

    def act(self, state, heightmap):
        return np.full(2, state[1] / 100)


def test_an_episode_that_flips_stops_while_the_others_go_on():
    sims = [_FakeSim(100), _FakeSim(3), _FakeSim(100)]
    runs = run_episodes(sims, OneAtATime([_Echo(), _Echo(), _Echo()]), 10, [7, 8, 9])
    assert [r.steps for r in runs] == [10, 3, 10]
    assert [r.flipped for r in runs] == [False, True, False]
    assert [r.seed for r in runs] == [7, 8, 9]
    for r in runs:
        np.testing.assert_allclose(r.actions, r.seed / 100)  # every row got its own episode's action
        np.testing.assert_allclose(r.states[:, 0], 0.1 * np.arange(r.steps + 1))
        np.testing.assert_allclose(r.torques[:, 0], np.arange(1, r.steps + 1))
        assert r.heightmaps.shape == (r.steps + 1, 21, 21)


def test_a_batched_policy_acts_as_one_policy_per_episode():
    design = Design.from_string("lwllwl")
    sims = [Simulator(design, make_terrain("stairs", 10.0)) for _ in range(3)]
    try:
        states = np.stack([s.reset(seed=i) for i, s in enumerate(sims)])
        heightmaps = np.stack([s.heightmap(x) for s, x in zip(sims, states)])
        batch = make_batch_controller(str(SHIPPED), design, 3)
        singles = [make_controller(str(SHIPPED), design) for _ in range(3)]
        batch.reset([0, 1, 2])
        for c in singles:
            c.reset(0)
        for _ in range(5):  # the recurrent state and the one-step latency carry over, row by row
            together = batch.act(states, heightmaps)
            alone = np.stack([c.act(x, h) for c, x, h in zip(singles, states, heightmaps)])
            np.testing.assert_allclose(together, alone, atol=1e-4)
            states = states + 0.01 * np.random.default_rng(0).standard_normal(states.shape)
        assert np.abs(together).max() > 0.05
    finally:
        for s in sims:
            s.close()


def test_batched_plans_are_the_plans_made_one_at_a_time_with_each_episodes_own_noise():
    design = Design.from_string("lwllwl")
    terrain = make_terrain("stairs", 10.0)
    with Simulator(design, terrain) as sim:
        starts = np.stack([sim.reset(seed=s) for s in (4, 5)])
    spec = f"planned:0.3:{SHIPPED}"
    batch = make_batch_controller(spec, design, 2, terrain=terrain, steps=20)
    batch.reset([4, 5])
    together = np.stack([batch.act(starts, None) for _ in range(20)], axis=1)
    for k, seed in enumerate((4, 5)):
        alone = make_controller(spec, design, terrain=terrain, steps=20)
        alone.reset(seed)
        plan = np.stack([alone.act(starts[k]) for _ in range(20)])
        np.testing.assert_allclose(together[k], plan, atol=1e-2)
    assert np.abs(together[0] - together[1]).max() > 0.1  # two seeds, two noise draws


def test_a_batch_of_one_is_the_single_episode_bit_for_bit():
    ck = str(SHIPPED)
    for spec in (ck, f"planned:0.3:{ck}"):
        a = run_batch([job(spec, 3)])[0]
        b = run_job(job(spec, 3))
        np.testing.assert_array_equal(a.states, b.states)


def test_batched_episodes_do_not_depend_on_the_number_of_workers():
    jobs = [job(str(SHIPPED), s, steps=12) for s in range(5)] + [job(f"planned:0.3:{SHIPPED}", s, steps=12)
                                                                for s in range(3)]
    serial = run_jobs(jobs, workers=1, progress=False)
    parallel = run_jobs(jobs, workers=2, progress=False)
    for j, a, b in zip(jobs, serial, parallel):
        assert a.seed == b.seed == j.seed
        np.testing.assert_array_equal(a.states, b.states)


def test_episodes_on_different_terrains_share_a_batch_and_keep_their_own_worlds():
    runs = run_batch([job(str(SHIPPED), 0, steps=12), job(str(SHIPPED), 0, terrain="curbs", steps=12)])
    assert [(r.terrain.split("-")[0], r.seed) for r in runs] == [("stairs", 0), ("curbs", 0)]
    assert not np.array_equal(runs[0].heightmaps, runs[1].heightmaps)


def test_run_batch_refuses_jobs_that_cannot_share_a_batch():
    with pytest.raises(ValueError, match="must share design, controller"):
        run_batch([job(str(SHIPPED), 0), job(str(SHIPPED), 1, design="wllllw")])
    planned = f"planned:0.3:{SHIPPED}"
    with pytest.raises(ValueError, match="for a planning controller, the terrain"):
        run_batch([job(planned, 0), job(planned, 1, height_cm=6.0)])
