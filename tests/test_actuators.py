"""The actuators' torque-speed line, from the catalog into every physics sub-step."""

import numpy as np
import pytest

from modbot.design.catalog import CATALOG, X5_9, X8_9, X8_16, available_torque
from modbot.design.design import Design
from modbot.sim.simulator import Simulator
from modbot.terrain import make_terrain


@pytest.mark.parametrize("actuator", [X5_9, X8_9, X8_16])
def test_torque_falls_linearly_from_peak_at_stall_to_zero_at_no_load(actuator):
    w0, peak = actuator.max_speed, actuator.peak_torque
    speeds = np.array([0.0, 0.25 * w0, 0.5 * w0, w0, 1.2 * w0])
    driving = actuator.available_torque(speeds, speeds + 1.0)  # pushing further the way the joint turns
    np.testing.assert_allclose(driving, [peak, 0.75 * peak, 0.5 * peak, 0.0, 0.0])
    # the same, turning the other way
    np.testing.assert_allclose(actuator.available_torque(-speeds, -speeds - 1.0), driving)
    # holding the target speed is driving too: the loop pushes with the motion against friction and load
    np.testing.assert_allclose(actuator.available_torque(speeds, speeds), driving)
    # braking (target much slower than the speed, or reversed): the current limit, the peak torque
    np.testing.assert_allclose(actuator.available_torque(speeds[1:], np.zeros(4)), peak)
    np.testing.assert_allclose(actuator.available_torque(speeds[1:], -speeds[1:]), peak)


def test_the_hebi_example_x8_9_cannot_hold_its_rated_torque_at_30_rpm():
    assert X8_9.available_torque(3.14, 4.0) < 0.01 * X8_9.continuous_torque
    assert available_torque(20.0, 3.14, 1.57, 3.14) == pytest.approx(10.0)


def test_urdf_effort_is_the_stall_torque():
    assert CATALOG.leg.joints[0].torque_limit == X8_9.peak_torque


def test_simulated_motor_torques_follow_the_line():
    """The motors' torques the simulator reports stay under what the line allows at the joint's speed: a hexapod
    swinging its legs at full command on the ground. Contacts make a few sub-steps chatter (a leg that carries the
    body loses its speed within one sub-step), so the check is on the 95th percentile, and on the mean torque of
    joints driving faster than 80 % of their no-load speed, which the line keeps under 20 % of the peak (the old
    model allowed 80 %)."""
    design = Design.from_string("llllll")
    with Simulator(design, make_terrain("flat", 0)) as sim:
        sim.reset(seed=0, perturb=False)
        excess, fast = [], []
        for t in range(48):
            action = np.where(np.arange(18) % 3 == 0, 1.0, -1.0) * (1 if (t // 6) % 2 else -1)
            state = sim.step(action)
            speed = np.array(state[12:].reshape(6, 6)[:, 3:]).ravel()
            limit = sim.available_torque(speed, speed + np.sign(speed))
            driving = sim.torques * speed > 0
            excess += list(((np.abs(sim.torques) - limit) / sim.max_torque)[driving])
            quick = driving & (np.abs(speed) > 0.8 * sim.max_speed)
            fast += list((np.abs(sim.torques) / sim.max_torque)[quick])
        assert len(excess) > 300 and len(fast) > 50  # the legs did drive, and at speed
        assert np.percentile(excess, 95) <= 0.02
        assert np.mean(fast) < 0.2


def test_a_spinning_wheel_stays_below_its_no_load_speed():
    design = Design.from_string("lnnnnw")
    with Simulator(design, make_terrain("flat", 0)) as sim:
        sim.reset(seed=0, perturb=False)
        for _ in range(24):
            state = sim.step(np.array([0, 0, 0, 0, 1.0]))
        drive_speed = state[-1]
        assert 0.6 * X8_9.max_speed < drive_speed < X8_9.max_speed
