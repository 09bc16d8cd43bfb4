"""Generated URDFs load in yourdfpy and PyBullet with the documented joints, limits and masses."""

import math

import pybullet as pb
import pytest
import yourdfpy

from modbot.design.catalog import CATALOG
from modbot.design.design import Design
from modbot.design.urdf import actuated_joint_names, build_urdf, total_mass, write_urdf

DESIGNS = ["llllll", "lwllwl", "wlllwl", "nnnwnn"]


@pytest.mark.parametrize("text", DESIGNS)
def test_urdf_loads_in_yourdfpy_and_pybullet(text, tmp_path):
    design = Design.from_string(text)
    path = write_urdf(design, tmp_path / f"{text}.urdf")
    urdf = yourdfpy.URDF.load(str(path))
    assert urdf.validate()
    assert urdf.actuated_joint_names == actuated_joint_names(design)
    assert len(urdf.actuated_joint_names) == design.num_joints

    client = pb.connect(pb.DIRECT)
    try:
        robot = pb.loadURDF(str(path), physicsClientId=client)
        n = pb.getNumJoints(robot, physicsClientId=client)
        infos = [pb.getJointInfo(robot, j, physicsClientId=client) for j in range(n)]
        names = [i[1].decode() for i in infos if i[2] == pb.JOINT_REVOLUTE]
        assert names == actuated_joint_names(design)
        mass = sum(pb.getDynamicsInfo(robot, j, physicsClientId=client)[0] for j in range(-1, n))
        assert mass == pytest.approx(total_mass(design), abs=1e-6)
    finally:
        pb.disconnect(client)


def test_total_mass_matches_hardware():
    # body 3.4 kg, leg module about 2.33 kg, wheel module about 1.55 kg (the hardware's masses)
    assert total_mass(Design.from_string("llllll")) == pytest.approx(3.4 + 6 * 2.33, abs=0.05)
    assert total_mass(Design.from_string("lwllwl")) == pytest.approx(3.4 + 4 * 2.33 + 2 * 1.55, abs=0.05)


def test_joint_limits_efforts_and_speeds_come_from_the_catalog():
    urdf = build_urdf(Design.from_string("lwllll"))
    joints = {j.name: j for j in urdf.robot.joints}
    hip, knee = joints["port1_leg_hip"], joints["port1_leg_knee"]
    assert (hip.limit.lower, hip.limit.upper) == pytest.approx((math.pi / 6, 5 * math.pi / 6))
    assert hip.limit.velocity == pytest.approx(3.14)
    assert hip.limit.effort == pytest.approx(0.8 * 20)
    assert knee.limit.effort == pytest.approx(0.8 * 13)
    assert joints["port2_wheel_drive"].type == "continuous"
    assert joints["port2_wheel_steer"].limit.upper == pytest.approx(math.pi / 3)


def test_foot_reach_and_height_at_nominal_joints():
    """At the joint centres the foot is ~0.45 m from the body centre and its sole ~0.19 m below the body."""
    design = Design.from_string("llllll")
    urdf = build_urdf(design)
    cfg = {n: j.nominal for n, j in zip(actuated_joint_names(design), [*CATALOG.leg.joints] * 6)}
    urdf.update_cfg(cfg)
    for port in range(1, 7):
        foot = urdf.get_transform(f"port{port}_leg_lower", "body")[:3, :] @ [CATALOG.leg.lower_length, 0, 0, 1]
        assert math.hypot(foot[0], foot[1]) == pytest.approx(0.451, abs=0.002)
        assert foot[2] - CATALOG.leg.foot_radius == pytest.approx(-0.19, abs=0.002)
        port_angle = CATALOG.body.ports[port - 1].angle
        assert math.atan2(foot[1], foot[0]) % (2 * math.pi) == pytest.approx(port_angle, abs=1e-6)
