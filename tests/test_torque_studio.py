"""The torque estimate beside the simulator's torque: the stepwise estimator the studio runs gives the episode
unroll's figures, and the studio's readouts carry both for the running design."""

import numpy as np
import pytest
import torch

from app.gui import torque_readout
from app.sim_worker import SimWorker
from modbot import paths
from modbot.control.registry import make_controller
from modbot.design.design import Design
from modbot.learn.torque import TorqueEstimator
from modbot.sim.rollout import run_episode
from modbot.sim.simulator import Simulator
from modbot.terrain import make_terrain
from modbot.train.torque import TorqueStepper, sequences, unroll
from test_app_session import Recorder, wait_until

SHIPPED = str(paths.checkpoints_dir() / "modbot-paper.pt")


def _estimator() -> TorqueEstimator:
    torch.manual_seed(0)
    return TorqueEstimator().eval()


def test_stepping_matches_the_episode_unroll():
    design = Design.from_string("lwllwl")
    sim = Simulator(design, make_terrain("stairs", 4.0, 0))
    try:
        run = run_episode(sim, make_controller(SHIPPED, design), 15, seed=3)
    finally:
        sim.close()
    est = _estimator()
    with torch.no_grad():
        whole = unroll(est, [sequences("lwllwl", [run])])[0][0][0].numpy()
    stepper = TorqueStepper(est, design)
    stepwise = np.stack([stepper.step(run.states[t], run.heightmaps[t], run.actions[t]) for t in range(run.steps)])
    assert stepwise.shape == (run.steps, design.num_joints)
    np.testing.assert_allclose(stepwise, whole, atol=1e-5)
    stepper.reset()
    assert np.allclose(stepper.step(run.states[0], run.heightmaps[0], run.actions[0]), whole[0], atol=1e-5)


def test_the_studio_shows_the_estimate_beside_the_simulator():
    rec = Recorder()
    design = Design.from_string("lwllwl")
    asked = []

    def factory(spec, d):
        asked.append(spec)
        return TorqueStepper(_estimator(), d) if spec.endswith(".pt") else None

    w = SimWorker(rec, design, ("flat", 0.0, 0), SHIPPED, fps=40, torque_factory=factory)
    w.start()
    try:
        assert w.ready.wait(60)
        w.submit("step")
        w.submit("step")
        assert wait_until(lambda: w.call(lambda w: w.stats.steps) >= 2, timeout=60)
        r = w.call(lambda w: w.readouts())
        assert asked[-1] == SHIPPED
        assert r["torque_sim"].shape == r["torque_estimate"].shape == (design.num_joints,)
        assert np.abs(r["torque_sim"]).max() > 0.1  # the legs hold the body up
        assert [m[:2] for m in r["torque_modules"]] == [(n.port, n.type) for n in design.modules]
        w.submit("controller", "tripod")
        assert wait_until(lambda: w.call(lambda w: w.main.spec) == "tripod", timeout=60)
        w.submit("step")
        assert wait_until(lambda: "torque_estimate" not in w.call(lambda w: w.readouts()), timeout=60)
    finally:
        w.stop()


def test_the_readout_pairs_each_joint():
    text = torque_readout([(1, "leg", 3), (2, "wheel", 2)], [1.0, -2.0, 0.5, 0.0, 3.0],
                          [1.5, -2.0, 0.5, 0.0, 3.0])
    assert "port 1 leg: +1.0/+1.5 -2.0/-2.0 +0.5/+0.5" in text and "port 2 wheel: +0.0/+0.0 +3.0/+3.0" in text
    assert f"{np.sqrt(0.25 / 5):.2f} N·m RMS" in text


@pytest.mark.parametrize("spec", ["tripod", "zero"])
def test_no_estimate_without_a_policy_file(spec):
    from app.sim_worker import default_torque_factory

    assert default_torque_factory(spec, Design.from_string("lwllwl")) is None
    assert default_torque_factory(SHIPPED, Design.from_string("lwllwl")) is None  # the shipped file has none
