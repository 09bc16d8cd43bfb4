"""Generated URDFs load in yourdfpy, PyBullet and urdfdom with the documented joints, limits and masses."""

import itertools
import math
import shutil
import subprocess

import pybullet as pb
import pytest
import yourdfpy
from lxml import etree

from modbot.design.catalog import CATALOG
from modbot.design.design import Design
from modbot.design.urdf import BULLET_MAX_LINE, actuated_joint_names, build_urdf, total_mass, urdf_string, write_urdf

ALL_DESIGNS = ["".join(p) for p in itertools.product("lwn", repeat=6) if set(p) != {"n"}]
CHECK_URDF = shutil.which("check_urdf")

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
    assert hip.limit.effort == pytest.approx(20)  # peak (stall) torque: the most the torque–speed line gives
    assert knee.limit.effort == pytest.approx(13)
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


def test_every_element_on_its_own_indented_line():
    text = urdf_string(Design.from_string("lwnwln"))
    lines = text.splitlines()
    assert lines[0].startswith("<?xml")
    assert lines[1] == '<robot name="modbot_lwnwln">' and lines[-1] == "</robot>"
    for line in lines[2:-1]:
        assert line.startswith("  "), line  # indented under <robot>
        assert line.count("<") == 1, line  # one element (or closing tag) per line
    elements = sum(1 for _ in etree.fromstring(text.encode()).iter())
    opening = sum(1 for line in lines[1:] if not line.lstrip().startswith("</"))
    assert opening == elements


def test_one_line_urdf_breaks_pybullet_and_the_written_file_does_not(tmp_path):
    """Why the generator pretty-prints: PyBullet reads a URDF in 8191-byte pieces of a line and joins them with
    newlines, so a one-line file longer than that is cut inside a token (here inside ``effort``)."""
    design = Design.from_string("wnwwnw")
    pretty = write_urdf(design, tmp_path / "pretty.urdf")
    one_line = tmp_path / "one_line.urdf"
    tree = etree.fromstring(pretty.read_bytes(), etree.XMLParser(remove_blank_text=True))
    one_line.write_bytes(etree.tostring(tree, xml_declaration=True, encoding="UTF-8"))
    body = one_line.read_text().splitlines()[1]
    assert body[:BULLET_MAX_LINE].endswith("<limit e")  # where PyBullet's reader cuts the line
    client = pb.connect(pb.DIRECT)
    try:
        with pytest.raises(pb.error):
            pb.loadURDF(str(one_line), physicsClientId=client)
        robot = pb.loadURDF(str(pretty), physicsClientId=client)
        assert pb.getNumJoints(robot, physicsClientId=client) == 8
    finally:
        pb.disconnect(client)


def _joint_counts(design: Design) -> tuple[int, int]:
    legs = sum(n.type == "leg" for n in design.modules)
    wheels = sum(n.type == "wheel" for n in design.modules)
    return legs, wheels


@pytest.mark.slow
def test_all_728_designs_load_in_pybullet_yourdfpy_and_urdfdom(tmp_path):
    """Every combination of leg, wheel and empty port on the six ports (3^6 - 1) is a URDF every consumer takes,
    with 3 joints per leg and 2 per wheel. urdfdom's ``check_urdf`` (Debian ``liburdfdom-tools``) is used where
    installed; the CI installs it."""
    assert len(ALL_DESIGNS) == 728
    client = pb.connect(pb.DIRECT)
    failures = []
    try:
        for k, ports in enumerate(ALL_DESIGNS):
            if k % 100 == 0:
                pb.resetSimulation(physicsClientId=client)  # keep the world small: load time grows with it
            design = Design.from_string(ports)
            legs, wheels = _joint_counts(design)
            expected = actuated_joint_names(design)
            assert len(expected) == 3 * legs + 2 * wheels
            path = write_urdf(design, tmp_path / f"{ports}.urdf")
            try:
                robot = pb.loadURDF(str(path), physicsClientId=client)
            except pb.error as err:
                failures.append(f"{ports}: pybullet: {err}")
                continue
            infos = [pb.getJointInfo(robot, j, physicsClientId=client)
                     for j in range(pb.getNumJoints(robot, physicsClientId=client))]
            moving = [i[1].decode() for i in infos if i[2] == pb.JOINT_REVOLUTE]
            if moving != expected:
                failures.append(f"{ports}: pybullet joints {moving}")
            urdf = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False)
            if urdf.actuated_joint_names != expected:
                failures.append(f"{ports}: yourdfpy joints {urdf.actuated_joint_names}")
            if CHECK_URDF:
                run = subprocess.run([CHECK_URDF, str(path)], capture_output=True, text=True)
                if run.returncode != 0 or "Successfully Parsed XML" not in run.stdout:
                    failures.append(f"{ports}: check_urdf: {run.stdout[-200:]} {run.stderr[-200:]}")
    finally:
        pb.disconnect(client)
    assert not failures, failures[:10]
    if not CHECK_URDF:
        pytest.skip("check_urdf not installed (apt-get install liburdfdom-tools): PyBullet and yourdfpy checked, "
                    "urdfdom not")
