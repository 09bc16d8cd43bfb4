"""The PyBullet simulator, observation function, gymnasium API, parallel runner and the tripod baseline."""

import os
import subprocess
import sys
import time

import numpy as np
import pybullet as pb
import pytest
from gymnasium.utils.env_checker import check_env

from modbot.control.registry import make_controller
from modbot.control.tripod import TripodController
from modbot.design.design import Design
from modbot.design.library import resolve_all
from modbot.paths import checkpoints_dir
from modbot.sim.config import NoiseConfig
from modbot.sim.gym_env import ModbotEnv
from modbot.sim.layout import DesignLayout
from modbot.sim.observation import ObservationFunction, observation_size
from modbot.control.parallel import EpisodeJob, run_jobs
from modbot.sim.rollout import Trajectory, run_episode
from modbot.sim.simulator import Simulator
from modbot.terrain import make_terrain


@pytest.fixture(scope="module")
def hexapod_sim():
    with Simulator(Design.from_string("llllll"), make_terrain("flat", 0)) as sim:
        yield sim


def test_state_layout_and_standing_height(hexapod_sim):
    state = hexapod_sim.reset(seed=0)
    assert state.shape == (DesignLayout.of(hexapod_sim.design).state_dim,)
    assert 0.15 < state[2] < 0.25  # resting body height ~0.17-0.20 m
    assert abs(state[3]) < 0.05 and abs(state[4]) < 0.05
    assert not hexapod_sim.flipped(state)


def test_same_seed_same_rollout_different_seed_differs(hexapod_sim):
    ctl = TripodController(hexapod_sim.design)
    a = run_episode(hexapod_sim, ctl, 30, seed=3)
    b = run_episode(hexapod_sim, ctl, 30, seed=3)
    c = run_episode(hexapod_sim, ctl, 30, seed=4)
    np.testing.assert_array_equal(a.states, b.states)
    assert not np.allclose(a.states[0], c.states[0])


def test_an_episode_does_not_depend_on_the_episodes_before_it_in_the_same_world():
    """Bullet keeps contact pairs, and their order, across a teleport: before ``reset`` rebuilt a stepped world, an
    episode of the shipped policy on staggered blocks came out otherwise after another episode in that world, and
    two ``modbot compare`` runs of one checkpoint differed in 10 of 36 cells (which worker ran which job)."""
    design, terrain = Design.from_string("wllllw"), make_terrain("staggered", 2.0)
    policy = make_controller(str(checkpoints_dir() / "modbot-paper.pt"), design)
    with Simulator(design, terrain) as fresh:
        alone = run_episode(fresh, policy, 200, seed=1)
    with Simulator(design, terrain) as reused:
        run_episode(reused, policy, 200, seed=0)
        after = run_episode(reused, policy, 200, seed=1)
    assert alone.distance > 2.0  # the policy crossed many blocks, so the first episode left many contact pairs
    np.testing.assert_array_equal(after.states, alone.states)


def test_velocity_and_position_limits_are_enforced():
    design = Design.from_string("lnnnnw")
    with Simulator(design, make_terrain("flat", 0)) as sim:
        sim.reset(seed=0, perturb=False)
        max_seen = np.zeros(design.num_joints)
        for _ in range(40):  # full speed one way: joints must stop at their limits
            state = sim.step(np.ones(design.num_joints))
            q = state[12:15]
            assert np.all(q <= sim.upper[:3] + 0.02)
            dq = np.concatenate([state[15:18], state[19:21]])
            max_seen = np.maximum(max_seen, np.abs(dq))
        # A load (here the falling body) can drive a joint past its no-load speed within a physics sub-step, before
        # the motor brakes it (catalog.motor_command): 1.13x for the knee here; without that braking, 1.57x.
        assert np.all(max_seen <= sim.max_speed * 1.15)
        assert np.all(np.abs(sim.torques) <= sim.max_torque + 1e-6)
        # the drive spins up towards its no-load speed (the one-legged body rocks, so its speed varies from step to
        # step); the torque-speed line keeps it below that speed under friction
        assert max_seen[4] > 0.8 * sim.max_speed[4]


def test_flip_detection():
    with Simulator(Design.from_string("llllll"), make_terrain("flat", 0)) as sim:
        sim.reset(seed=0)
        pb.resetBasePositionAndOrientation(sim.robot, (0, 0, 0.5), pb.getQuaternionFromEuler((3.0, 0, 0)),
                                           physicsClientId=sim.client)
        assert sim.flipped()


def test_observation_drops_odometry_adds_noise_and_latency():
    design = Design.from_string("lwllwl")
    clean = ObservationFunction(design, NoiseConfig.off(), latency_steps=1)
    s0, s1 = np.arange(42.0), np.arange(42.0) + 100
    hm = np.zeros((21, 21))
    first = clean(s0, hm)
    second = clean(s1, hm)
    np.testing.assert_array_equal(first[:5], s0[[3, 4, 9, 10, 11]])  # roll, pitch, angular velocity
    np.testing.assert_array_equal(second[:5], s0[[3, 4, 9, 10, 11]])  # one step late
    np.testing.assert_array_equal(second[5:11], s0[12:18])  # the first module's reading as it is
    assert second.shape == (observation_size(design),)
    noisy = ObservationFunction(design, NoiseConfig(), latency_steps=0, seed=0)(s1, hm)[:5]
    assert not np.allclose(noisy, s1[[3, 4, 9, 10, 11]])
    assert np.abs(noisy - s1[[3, 4, 9, 10, 11]]).max() < 0.5


# The observation space is unbounded on purpose (rates and heightmap values have no fixed range); the checker's
# advice to bound it does not apply.
@pytest.mark.filterwarnings("ignore:.*Box observation space (minimum|maximum) value is:UserWarning")
def test_gymnasium_api():
    env = ModbotEnv("lwllwl", "stairs", 4.0, max_steps=20)
    try:
        check_env(env, skip_render_check=True)
        obs, _ = env.reset(seed=1)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            total += reward
            done = terminated or truncated
        assert env.observation_space.contains(obs)
    finally:
        env.close()


def test_parallel_runner_matches_serial():
    jobs = [EpisodeJob(design="lwllwl", terrain="curbs", height_cm=6, controller="tripod", seed=s, steps=24)
            for s in range(3)]
    serial = run_jobs(jobs, workers=1, progress=False)
    parallel = run_jobs(jobs, workers=2, progress=False)
    for a, b in zip(serial, parallel):
        np.testing.assert_allclose(a.states, b.states)
        assert a.torques.shape == (24, 16) and np.abs(a.torques).sum() > 0


def test_jobs_run_in_this_process_use_one_torch_thread_and_restore_the_callers(monkeypatch):
    import torch

    from modbot.control import parallel

    seen = []
    monkeypatch.setattr(parallel, "run_batch",
                        lambda jobs: seen.append(torch.get_num_threads()) or [j.seed for j in jobs])
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        jobs = [EpisodeJob(design="lwllwl", terrain="flat", height_cm=0, controller="zero", seed=s) for s in range(2)]
        assert run_jobs(jobs, workers=1, progress=False) == [0, 1]
        assert seen == [1, 1] and torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)


@pytest.mark.slow
def test_tripod_walks_every_shipped_design_on_flat_ground():
    """The baseline must walk: at least 4 m in 200 steps for every shipped design."""
    designs = resolve_all(["train", "test", "llllll"])
    jobs = [EpisodeJob(design=d.to_string(), terrain="flat", height_cm=0, controller="tripod", seed=0)
            for d in designs]
    for design, traj in zip(designs, run_jobs(jobs, progress=False)):
        assert not traj.flipped
        assert traj.distance >= 4.0, f"{design}: {traj.distance:.2f} m"


def test_heading_error_is_the_wrapped_yaw_at_the_end():
    def ending_at(yaw: float) -> Trajectory:
        states = np.zeros((3, 12))
        states[-1, 5] = yaw
        return Trajectory("lwllwl", "flat", 0.0, 0, states, np.zeros((2, 1)), np.zeros((2, 1)),
                          np.zeros((3, 21, 21)), False)

    assert ending_at(-0.3).heading_error == pytest.approx(0.3)
    assert ending_at(3.5).heading_error == pytest.approx(2 * np.pi - 3.5)  # past ±π it is the shorter way back


def test_controller_specs_and_their_errors():
    design = Design.from_string("lwllwl")
    small, default = make_controller("spline:0.1", design), make_controller("spline", design)
    small.reset(3)
    default.reset(3)
    state = np.zeros(DesignLayout.of(design).state_dim)
    assert np.abs(small.act(state)).max() < np.abs(default.act(state)).max()
    for bad in ("spline:-1", "spline:fast"):
        with pytest.raises(ValueError, match="scale after ':' must be a positive number"):
            make_controller(bad, design)
    with pytest.raises(ValueError, match="expected one of tripod, zero, spline"):
        make_controller("walk", design)


def test_workers_exit_when_their_parent_is_killed(tmp_path):
    """A killed training run must not leave simulation workers behind, holding memory and cores."""
    script = (
        "import time\n"
        "from modbot.control.parallel import EpisodeJob, WorkerPool\n"
        "if __name__ == '__main__':\n"
        "    pool = WorkerPool(2)\n"
        "    pool.run([EpisodeJob('lwllwl', 'flat', 0, 'zero', seed=k, steps=2) for k in range(2)], progress=False)\n"
        "    print(' '.join(str(p) for p in pool._executor._processes), flush=True)\n"
        "    time.sleep(60)\n")
    path = tmp_path / "pool.py"
    path.write_text(script)
    proc = subprocess.Popen([sys.executable, str(path)], stdout=subprocess.PIPE, text=True)
    workers = [int(p) for p in proc.stdout.readline().split()]
    assert len(workers) == 2
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + 30  # a worker may still be importing torch when its parent dies
    while time.monotonic() < deadline and any(_alive(p) for p in workers):
        time.sleep(0.2)
    assert not any(_alive(p) for p in workers)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:
        return f.read().split(")")[-1].split()[0] != "Z"  # a zombie has exited already
