"""The contact inputs of the dynamics model and the policy: limb forward kinematics against PyBullet, heightmap
reads, clearances."""

import numpy as np
import pytest
import torch
from pydantic import ValidationError

from modbot.learn.dynamics import DynamicsConfig, ModularDynamics
from modbot.learn.foot_clearance import (CLEARANCE_SCALE, CONTACT, contact_input_size, contact_inputs,
                                         heightmap_at, leg_contact, tyre_slip)
from modbot.learn.frames import YAW, yaw_to_world
from modbot.learn.graph import compile_batch, compile_design
from modbot.learn.limb_patch import HEIGHTMAP_EXTENT, HEIGHTMAP_POINTS
from modbot.learn.policy import ModularPolicy, PolicyConfig, observe


def _world_contacts_from_pybullet(sim):
    """Foot sole / lowest tyre points in the world from PyBullet's own link frames, keyed by (type, port)."""
    import pybullet as pb

    from modbot.design.catalog import CATALOG

    names = [pb.getJointInfo(sim.robot, i, physicsClientId=sim.client)[12].decode()
             for i in range(pb.getNumJoints(sim.robot, physicsClientId=sim.client))]
    positions, quats = sim.link_poses()
    out = {}
    for node in sim.design.modules:
        if node.type == "leg":
            k = 1 + names.index(f"port{node.port}_leg_lower")
            w, x, y, z = quats[k]
            rot = np.array(pb.getMatrixFromQuaternion((x, y, z, w))).reshape(3, 3)
            point = positions[k] + rot @ np.array([CATALOG.leg.lower_length, 0, 0]) - [0, 0, CATALOG.leg.foot_radius]
        else:
            k = 1 + names.index(f"port{node.port}_wheel_wheel")
            w, x, y, z = quats[k]
            axle = np.array(pb.getMatrixFromQuaternion((x, y, z, w))).reshape(3, 3)[:, 0]  # the drive axis
            down = np.array([0.0, 0.0, -1.0]) + axle * axle[2]  # straight down, less its part along the axle
            point = positions[k] + CATALOG.wheel.radius * down / np.linalg.norm(down)
        out[(node.type, node.port - 1)] = point
    return out


def test_limb_kinematics_agree_with_the_simulator_while_the_robot_moves():
    from modbot.design.design import Design
    from modbot.sim.simulator import Simulator
    from modbot.terrain import make_terrain

    design = "lwllwl"
    g = compile_batch([design], 1)
    rng = np.random.default_rng(0)
    worst = 0.0
    with Simulator(Design.from_string(design), make_terrain("flat", 0)) as sim:
        state = sim.reset(seed=0)
        for _ in range(12):
            packed = g.pack_state([torch.tensor(state, dtype=torch.float64)[None]])
            body = packed["body"]
            truth = _world_contacts_from_pybullet(sim)
            for t, (contact, n) in CONTACT.items():
                ports = g.limb_port[t]
                local = contact(ports, packed[t][:, :n], body[0, 3].expand(len(ports)), body[0, 4].expand(len(ports)))
                world = body[0, :3] + yaw_to_world(local, body[0, YAW].expand(len(ports)))
                for row, port in enumerate(ports.tolist()):
                    worst = max(worst, float(np.abs(world[row].numpy() - truth[(t, port)]).max()))
            state = sim.step(np.clip(rng.normal(0, 0.7, len(sim.joints)), -1, 1))
    assert abs(state[3]) + abs(state[4]) > 0.02  # it tilted, so roll and pitch were exercised
    assert worst < 1e-3


def test_tyre_slip_agrees_with_the_simulator_while_wheels_skid_and_roll():
    """The slip the reward reads from a state (body motion, steer rate, drive spin) against the velocity of the
    lowest tyre point from PyBullet's own link velocities, through random smooth commands that make the wheels
    skid, for a corner and a middle wheel, with the body up to 0.5 rad off level (beyond that it is falling over)."""
    from modbot.control.registry import make_controller
    from modbot.design.design import Design
    from modbot.sim.simulator import Simulator
    from modbot.terrain import make_terrain

    g = compile_batch(["wlllwl"], 1)
    errors, speeds = [], []
    with Simulator(Design.from_string("wlllwl"), make_terrain("flat", 0)) as sim:
        controller = make_controller("spline:0.3", sim.design)
        controller.reset(0)
        state = sim.reset(seed=0)
        for _ in range(80):
            state = sim.step(controller.act(state, None))
            if abs(state[3]) > 0.5 or abs(state[4]) > 0.5:
                continue
            mine = tyre_slip(g, g.pack_state([torch.tensor(state, dtype=torch.float64)[None]])).numpy()
            c, s = np.cos(state[YAW]), np.sin(state[YAW])
            for row, v in enumerate(sim.tyre_velocities()):
                truth = np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1]])
                errors.append(np.abs(mine[row] - truth).max())
                speeds.append(np.linalg.norm(truth))
    assert len(errors) >= 100 and np.mean(speeds) > 0.05  # enough steps, and the wheels did skid
    assert np.mean(errors) < 0.01 and max(errors) < 0.05


def test_heightmap_reads_are_bilinear_in_x_along_rows_and_y_along_columns():
    axis = torch.linspace(-HEIGHTMAP_EXTENT / 2, HEIGHTMAP_EXTENT / 2, HEIGHTMAP_POINTS, dtype=torch.float64)
    gx, gy = torch.meshgrid(axis, axis, indexing="ij")
    maps = torch.stack([0.3 * gx - 0.2 * gy + 0.05, -gx + 0.1])  # two body rows, linear maps read exactly
    xy = torch.tensor([[0.31, -0.12], [0.0, 0.0], [-0.5, 0.66]], dtype=torch.float64, requires_grad=True)
    rows = torch.tensor([0, 1, 0])
    got = heightmap_at(maps, rows, xy)
    want = torch.stack([0.3 * xy[0, 0] - 0.2 * xy[0, 1] + 0.05, -xy[1, 0] + 0.1,
                        0.3 * xy[2, 0] - 0.2 * xy[2, 1] + 0.05])
    torch.testing.assert_close(got, want)
    got.sum().backward()
    torch.testing.assert_close(xy.grad[0], torch.tensor([0.3, -0.2], dtype=torch.float64))
    edge = heightmap_at(maps, torch.tensor([1]), torch.tensor([[5.0, 0.0]], dtype=torch.float64))
    torch.testing.assert_close(edge, torch.tensor([-HEIGHTMAP_EXTENT / 2 + 0.1], dtype=torch.float64))


def _standing(design: str, body_z: float) -> tuple:
    from modbot.design.catalog import CATALOG

    g = compile_batch([design], 1)
    state = torch.zeros(1, compile_design(design).state_dim)
    packed = g.pack_state([state])
    packed["body"][:, 2] = body_z
    for t in ("leg", "wheel"):
        for row, port in enumerate(g.limb_port[t].tolist()):
            n = CONTACT[t][1]
            packed[t][row, :n] = torch.tensor(CATALOG.standing_angles(t, port + 1)[:n])
    return g, packed


def test_clearances_see_the_ground_under_each_foot_and_a_riser_ahead():
    g, state = _standing("lwllwl", 0.2)
    axis = torch.linspace(-HEIGHTMAP_EXTENT / 2, HEIGHTMAP_EXTENT / 2, HEIGHTMAP_POINTS)
    gx = axis[:, None].expand(HEIGHTMAP_POINTS, HEIGHTMAP_POINTS)
    riser_at = 0.45  # a 10 cm step between the front feet (x ~ 0.37 m) and the first probe (0.15 m ahead)
    heightmap = torch.where(gx > riser_at, 0.1 - 0.2, -0.2)[None]
    probes = (0.15,)
    inputs = contact_inputs(g, state, heightmap, probes, clip=1.0)
    assert inputs["leg"].shape == (4, contact_input_size(probes)) and inputs["wheel"].shape == (2, 5)
    # standing angles: no offset from the nominal contact, and every sole on the ground (the step is further on)
    torch.testing.assert_close(inputs["leg"][:, :3], torch.zeros(4, 3))
    level_body = torch.zeros(4)
    leg_sole = leg_contact(g.limb_port["leg"], state["leg"][:, :3], level_body, level_body)
    torch.testing.assert_close(inputs["leg"][:, 3] * CLEARANCE_SCALE, leg_sole[:, 2] + 0.2)
    ahead = inputs["leg"][:, 4] * CLEARANCE_SCALE - inputs["leg"][:, 3] * CLEARANCE_SCALE
    front = leg_sole[:, 0] + 0.15 > riser_at + 0.075  # probes past the interpolated edge see the whole step
    assert front.any() and (~front).any()
    torch.testing.assert_close(ahead[front], torch.full((int(front.sum()),), -0.1))
    assert torch.all(ahead[~front] > -0.1 + 1e-3)


def test_the_model_takes_contact_inputs_with_gradient_to_pose_and_heightmap():
    g, state = _standing("lwllwl", 0.2)
    cfg = DynamicsConfig(contact_probes=(0.075, 0.15))
    model = ModularDynamics(cfg)
    heightmap = torch.full((1, HEIGHTMAP_POINTS, HEIGHTMAP_POINTS), -0.2, requires_grad=True)
    state = {t: v.clone().requires_grad_(t == "leg") for t, v in state.items()}
    action = {t: torch.zeros(v.shape[0], 3 if t == "leg" else 2) for t, v in state.items() if t != "body"}
    out = model(g, state, action, heightmap)
    out["body"].sum().backward()
    assert heightmap.grad.abs().sum() > 0 and state["leg"].grad[:, :3].abs().sum() > 0
    restored = ModularDynamics.from_checkpoint(model.to_checkpoint())
    torch.testing.assert_close(restored(g, state, action, heightmap)["body"], out["body"])


@pytest.mark.parametrize("overrides, field", [({"contact_probes": (0.5,)}, "contact_probes"),
                                              ({"contact_probes": (-0.1,)}, "contact_probes"),
                                              ({"contact_probes": (0.1,), "gnn": {"heightmap": False}},
                                               "contact_probes")])
def test_bad_probe_settings_are_refused_with_the_field_named(overrides, field):
    with pytest.raises(ValidationError, match=field):
        DynamicsConfig(**overrides)


def test_the_policy_sees_the_models_contact_inputs_worked_out_from_its_observation():
    g, state = _standing("lwllwl", 0.2)
    state["body"][:, 3:5] = torch.tensor([0.1, -0.15])  # rolled and pitched: the feet's heights change
    state["leg"][:, :3] += torch.tensor([0.2, -0.3, 0.25])
    axis = torch.linspace(-HEIGHTMAP_EXTENT / 2, HEIGHTMAP_EXTENT / 2, HEIGHTMAP_POINTS)
    heightmap = torch.where(axis[:, None].expand(HEIGHTMAP_POINTS, HEIGHTMAP_POINTS) > 0.45, -0.1, -0.2)[None]
    probes = (0.075, 0.15)
    policy = ModularPolicy(PolicyConfig(contact_probes=probes))
    obs = observe(g, state, heightmap)
    inputs = policy.network_inputs(g, obs.nodes, obs.heightmap, policy.input_norm.normalize(obs.nodes))
    want = contact_inputs(g, state, heightmap, probes, clip=1.0)
    for t in ("leg", "wheel"):
        width = obs.nodes[t].shape[1]
        torch.testing.assert_close(inputs[t][:, width:], want[t])
        assert policy.net.encoders[t][0][0].in_features == width + contact_input_size(probes)
    assert inputs["body"].shape[1] == obs.nodes["body"].shape[1]
    hidden = policy.initial_hidden(None, g)
    action, _, _ = policy.act(obs, hidden, deterministic=True)
    restored = ModularPolicy.from_checkpoint(policy.to_checkpoint())
    torch.testing.assert_close(restored.act(obs, hidden, deterministic=True)[0]["leg"], action["leg"])


def test_a_policy_without_a_heightmap_is_refused_contact_inputs():
    with pytest.raises(ValidationError, match="policy.contact_probes"):
        PolicyConfig(contact_probes=(0.1,), gnn={"heightmap": False, "update": "gru"})
    with pytest.raises(ValidationError, match="contact_probes"):
        PolicyConfig(contact_probes=(0.4,))
