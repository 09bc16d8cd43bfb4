"""Where each limb meets the ground, and how far above the terrain it is: contact inputs for the dynamics model.

At a 10 cm riser the simulated robot stalls while a model fed only joint angles and the body's heightmap predicts
it walking on (docs/results.md, Sessions 15 and 21): whether a foot is blocked depends on where the foot is against
the riser, which the network would have to work out from joint angles through the leg's kinematics and match to
heightmap cells. ``DynamicsConfig.contact_probes`` hands every limb that answer directly instead:

- its contact point (the lowest point of a leg's foot sphere or of a wheel's tyre) by forward kinematics of the
  state's joint angles and the body's roll and pitch, in the heading frame the heightmap uses, relative to the
  point at the standing angles on that port with the body level (so inputs stay of order one on every port);
- its clearance, contact height minus terrain height, read from the heightmap at the contact point and at each
  probe distance ahead of it along +x (bilinear, so differentiable in the pose and the joint angles).

All of it is geometry of the catalog's modules (``modbot.design.urdf`` builds the same chain), so nothing here is
learned or fitted; inputs are in :data:`CLEARANCE_SCALE` units, clipped like the heightmap. :func:`tyre_slip`, how
fast a tyre's contact point slides over the ground, is the same geometry differentiated in time, for the reward.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Annotated

import torch
from pydantic import AfterValidator
from torch import Tensor

from modbot.design.catalog import CATALOG
from modbot.design.design import NUM_PORTS
from modbot.learn.frames import PITCH, ROLL, VX, WX, WZ, YAW, world_to_yaw
from modbot.learn.graph import GraphBatch, NodeTensors
from modbot.learn.limb_patch import HEIGHTMAP_EXTENT, HEIGHTMAP_POINTS, HEIGHTMAP_SPACING

CLEARANCE_SCALE = 0.1
"""m per unit of contact input (positions and clearances of a few cm to a few dm enter of order one)."""


def _port_geometry() -> tuple[Tensor, Tensor, Tensor]:
    ports = CATALOG.body.ports[:NUM_PORTS]
    return (torch.tensor([p.x for p in ports]), torch.tensor([p.y for p in ports]),
            torch.tensor([p.angle for p in ports]))


PORT_X, PORT_Y, PORT_ANGLE = _port_geometry()


def leg_contact(port: Tensor, angles: Tensor, roll: Tensor, pitch: Tensor) -> Tensor:
    """Lowest points ``(rows, 3)`` of the foot spheres of legs on 0-based ``port`` with joint angles ``(rows, 3)``
    (hip, shoulder, knee), in the heading frame centred on the body's centre of mass (the state's position)."""
    leg, body = CATALOG.leg, CATALOG.body
    hip, shoulder, knee = angles.unbind(-1)
    heading = PORT_ANGLE.to(angles)[port] - math.pi / 2 + hip  # the hip link's x axis, as in the URDF
    reach = leg.upper_length * torch.cos(shoulder) + leg.lower_length * torch.cos(shoulder + knee)
    drop = leg.upper_length * torch.sin(shoulder) + leg.lower_length * torch.sin(shoulder + knee)
    centre = torch.stack([PORT_X.to(angles)[port] + reach * torch.cos(heading) - body.com_x,
                          PORT_Y.to(angles)[port] + reach * torch.sin(heading),
                          body.half_thickness + leg.shoulder_height - drop], -1)
    return level(centre, roll, pitch) - centre.new_tensor([0.0, 0.0, leg.foot_radius])


def wheel_contact(port: Tensor, angles: Tensor, roll: Tensor, pitch: Tensor) -> Tensor:
    """Lowest tyre points ``(rows, 3)`` (frame as :func:`leg_contact`) of wheels with steer angles ``(rows, 1)``:
    one radius from the axle centre, straight down within the wheel's plane (so tilted wheels are right too)."""
    wheel, body = CATALOG.wheel, CATALOG.body
    heading = PORT_ANGLE.to(angles)[port] + angles[:, 0]
    axis = torch.stack([torch.cos(heading), torch.sin(heading), torch.zeros_like(heading)], -1)
    centre = torch.stack([PORT_X.to(angles)[port] - body.com_x, PORT_Y.to(angles)[port],
                          torch.full_like(heading, -body.half_thickness - wheel.axle_drop)], -1)
    centre = level(centre + wheel.axle_offset * axis, roll, pitch)
    axis = level(axis, roll, pitch)
    down = torch.stack([axis[:, 2] * axis[:, 0], axis[:, 2] * axis[:, 1], axis[:, 2] ** 2 - 1], -1)  # -z off the axle
    return centre + wheel.radius * down / down.norm(dim=-1, keepdim=True).clamp_min(1e-6)


def tyre_slip(graph: GraphBatch, state: NodeTensors) -> Tensor:
    """Horizontal velocity ``(wheel rows, 2)`` in m/s, heading frame, of each tyre's lowest point over the ground:
    zero when the wheel rolls without skidding. That point moves with the body (its velocity, and its angular
    velocity about the centre of mass: a pitching gait swings a tyre 0.2 m below the body by tenths of a m/s),
    plus the steer rate swinging the wheel about its steer axis, plus the drive's spin along the rolling direction."""
    wheel, body = CATALOG.wheel, state["body"]
    rows, owner, port = state["wheel"], graph.limb_body["wheel"], graph.limb_port["wheel"]
    b = body[owner]
    roll, pitch = b[:, ROLL], b[:, PITCH]
    heading = PORT_ANGLE.to(rows)[port] + rows[:, 0]  # the axle's direction in the body frame, as in wheel_contact
    rolling = torch.stack([-torch.sin(heading), torch.cos(heading), torch.zeros_like(heading)], -1)  # rim velocity
    arm = wheel_contact(port, rows[:, :1], roll, pitch)  # at the contact for a positive spin; arm from the COM
    velocity = world_to_yaw(b[:, VX:VX + 3], b[:, YAW]) + torch.linalg.cross(level(b[:, WX:WZ + 1], roll, pitch), arm)
    own = (wheel.axle_offset * rows[:, 1] + wheel.radius * rows[:, 2])[:, None] * level(rolling, roll, pitch)
    return (velocity + own)[:, :2]


CONTACT = {"leg": (leg_contact, 3), "wheel": (wheel_contact, 1)}
"""Per limb type: its contact function and how many joint angles lead its state."""


def level(points: Tensor, roll: Tensor, pitch: Tensor) -> Tensor:
    """Body-frame vectors ``(rows, 3)`` in the heading (yaw-only) frame: ``R_y(pitch) R_x(roll) p`` (PyBullet's
    Euler order, world = R_z(yaw) R_y(pitch) R_x(roll) body)."""
    x, y, z = points.unbind(-1)
    cr, sr, cp, sp = torch.cos(roll), torch.sin(roll), torch.cos(pitch), torch.sin(pitch)
    y1, z1 = cr * y - sr * z, sr * y + cr * z
    return torch.stack([cp * x + sp * z1, y1, -sp * x + cp * z1], -1)


def heightmap_at(heightmap: Tensor, body_row: Tensor, xy: Tensor) -> Tensor:
    """Bilinear heightmap values ``(rows,)`` at heading-frame points ``xy (rows, 2)`` of body rows ``body_row``,
    from ``(B, 21, 21)`` or ``(B, 441)`` maps; points beyond the map read its edge."""
    flat = heightmap.reshape(-1)
    last = HEIGHTMAP_POINTS - 1
    grid = ((xy + HEIGHTMAP_EXTENT / 2) / HEIGHTMAP_SPACING).clamp(0, last)
    lo = grid.detach().floor().clamp(max=last - 1)
    frac = grid - lo
    i, j = lo.long().unbind(-1)
    fi, fj = frac.unbind(-1)
    base = body_row * HEIGHTMAP_POINTS ** 2 + i * HEIGHTMAP_POINTS + j

    def at(di: int, dj: int) -> Tensor:
        return flat.index_select(0, base + di * HEIGHTMAP_POINTS + dj)

    return ((1 - fi) * ((1 - fj) * at(0, 0) + fj * at(0, 1)) + fi * ((1 - fj) * at(1, 0) + fj * at(1, 1)))


def _nominal_contacts() -> dict[str, Tensor]:
    ports = torch.arange(NUM_PORTS)
    out = {}
    for t, (contact, n) in CONTACT.items():
        standing = torch.tensor([CATALOG.standing_angles(t, p + 1)[:n] for p in range(NUM_PORTS)])
        level_body = torch.zeros(NUM_PORTS)
        out[t] = contact(ports, standing, level_body, level_body)
    return out


NOMINAL_CONTACT = _nominal_contacts()
"""``{limb type: (ports, 3)}`` contact points at the standing angles on a level body, the inputs' zero."""


def contact_input_size(probes: Sequence[float]) -> int:
    """Contact inputs per limb for ``probes`` (0 when off): 3 position offsets and one clearance at the
    contact plus one per probe."""
    return 4 + len(probes) if probes else 0


def contact_inputs(graph: GraphBatch, state: NodeTensors, heightmap: Tensor, probes: Sequence[float],
                   clip: float) -> NodeTensors:
    """``{limb type: (rows, contact_input_size(probes))}`` for the limbs of the batch (see the module docstring);
    clearances are clipped to ±``clip`` m before scaling."""
    body = state["body"]
    return limb_contact_inputs(graph, state, body[:, ROLL], body[:, PITCH], heightmap, probes, clip)


def limb_contact_inputs(graph: GraphBatch, limbs: NodeTensors, roll: Tensor, pitch: Tensor, heightmap: Tensor,
                        probes: Sequence[float], clip: float) -> NodeTensors:
    """:func:`contact_inputs` from the limbs' rows (joint angles first) and each body's ``roll`` and ``pitch``
    ``(N_body,)``: all a policy observes besides the heightmap, so a policy can have the same inputs."""
    ahead = torch.tensor([0.0, *probes], dtype=roll.dtype, device=roll.device)
    k = ahead.shape[0]
    out = {}
    for t, (contact, n) in CONTACT.items():
        rows = limbs[t]
        if rows.shape[0] == 0:
            out[t] = rows.new_zeros(0, contact_input_size(probes))
            continue
        port, owner = graph.limb_port[t], graph.limb_body[t]
        point = contact(port, rows[:, :n], roll[owner], pitch[owner])
        offset = point - NOMINAL_CONTACT[t].to(roll)[port]
        xy = point[:, None, :2] + torch.stack([ahead, torch.zeros_like(ahead)], -1)  # (rows, k, 2)
        ground = heightmap_at(heightmap, owner.repeat_interleave(k), xy.reshape(-1, 2)).view(-1, k)
        clearance = (point[:, 2:3] - ground).clamp(-clip, clip)
        out[t] = torch.cat([offset, clearance], -1) / CLEARANCE_SCALE
    return out


def _probes_on_map(probes: tuple[float, ...]) -> tuple[float, ...]:
    for d in probes:
        if not 0 < d <= 0.3:
            raise ValueError(f"contact_probes: each distance must be in (0, 0.3] m (the foot stays inside the "
                             f"1.5 m heightmap), got {d}")
    return probes


def check_probes_have_heightmap(probes: Sequence[float], heightmap: bool, section: str) -> None:
    """Refuse contact probes on a network without a heightmap (its clearances are read from it)."""
    if probes and not heightmap:
        raise ValueError(f"{section}contact_probes: clearances are read from the heightmap; set "
                         f"{section}gnn.heightmap: true or {section}contact_probes: []")


ContactProbes = Annotated[tuple[float, ...], AfterValidator(_probes_on_map)]
"""A config field of probe distances ahead of each limb's contact point (m), checked to stay on the heightmap."""
