"""modbot ppo: the model-free baseline gets MBRL's reward terms, and a few hundred steps of training write the CSV
of protocol evaluations."""

import csv

import numpy as np
import pytest

from modbot.bench.ppo import make_env_class
from modbot.cli import main
from modbot.sim.config import NoiseConfig

OFF = NoiseConfig.off().model_dump()


def _env(reward):
    return make_env_class()("lwllwl", "flat", reward, OFF, 20, 2.0, seed=3)


def test_the_reward_is_mbrls_terms_on_the_simulated_step():
    forward_only = _env({"forward": 1.0, "roll": 0, "pitch": 0, "yaw": 0, "lateral": 0, "effort": 0, "stance": 0})
    full = _env({"stance": 0.2})
    try:
        rng = np.random.default_rng(0)
        forward_only.reset(seed=1)
        full.reset(seed=1)
        gaps = []
        for _ in range(8):
            action = rng.uniform(-1, 1, forward_only.action_space.shape)
            x0 = forward_only.current._state[0]
            _, r_forward, *_ = forward_only.step(action)
            assert r_forward == pytest.approx(forward_only.current._state[0] - x0, abs=1e-6)
            _, r_full, *_ = full.step(action)
            gaps.append(r_forward - r_full)  # same start and actions: the penalties' share
        assert min(gaps) > 0  # every step pays effort and stance
    finally:
        forward_only.close()
        full.close()


def test_heights_follow_the_curriculum_level():
    env = _env({})
    try:
        env.reset(seed=0)
        assert set(env.envs) == {0.0}
        env.set_level(2)
        for k in range(12):
            env.reset(seed=k)
        assert set(env.envs) <= {0.0, 2.0, 4.0} and 4.0 in env.envs
    finally:
        env.close()


def test_a_few_hundred_steps_write_the_evaluations(tmp_path):
    out = tmp_path / "ppo.csv"
    assert main(["ppo", "--steps", "240", "--eval-every", "120", "--n-steps", "20", "--episodes", "1",
                 "--height-cm", "2", "--no-subprocess", "--out", str(out)]) == 0
    rows = list(csv.DictReader(out.open()))
    assert [int(r["steps"]) for r in rows] == [0, 120, 240]
    assert all(np.isfinite(float(r["dist_2cm"])) for r in rows)
    assert {"dist_2cm_wllllw", "dist_2cm_lwllwl", "dist_2cm_llwwll"} <= set(rows[0])
    assert (tmp_path / "ppo.json").exists()


def test_bad_input_exits_2(tmp_path, capsys):
    assert main(["ppo", "--steps", "0", "--out", str(tmp_path / "x.csv")]) == 2
    assert "--steps" in capsys.readouterr().err
    assert not (tmp_path / "x.csv").exists()


def test_an_interrupted_run_resumes_from_its_last_evaluation(tmp_path):
    from modbot.bench.ppo import train_ppo

    out = tmp_path / "ppo.csv"
    args = dict(config_name="paper", out=out, total_steps=240, wall_seconds=None, eval_every=120, heights_cm=[2.0],
                episodes=1, n_steps=20, subprocess=False)

    def stop_after_the_second_evaluation(message: str) -> None:
        if message.startswith("ppo: 120 steps"):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_ppo(**args, say=stop_after_the_second_evaluation)
    assert [int(r["steps"]) for r in csv.DictReader(out.open())] == [0, 120]
    said = []
    rows = train_ppo(**args, say=said.append)
    assert said[0].startswith("ppo: resuming") and "at 120 steps" in said[0]
    assert [r["steps"] for r in rows] == [0, 120, 240]  # the saved rows, then the rest: not 360 steps in all
    with pytest.raises(ValueError, match="other settings"):
        train_ppo(**(args | {"eval_every": 60}), say=said.append)
