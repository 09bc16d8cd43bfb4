"""Support geometry of a design at rest: where its feet and wheels touch flat ground, where its centre of mass
lies, and how far that centre lies inside the polygon the contacts span.

Everything is in the body frame (x forward, y left, metres) with the body level, from the catalog alone: a leg's
foot sits below its knee with the hip turned ``hip_offset`` from radial (0 is the joint centre), a wheel touches the
ground below its axle centre, steered to roll along x (``Port.forward_steer``). Module masses are lumped per
link at the link's centre, as the URDF builds them; the error is a few millimetres next to margins of centimetres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from modbot.design.catalog import CATALOG
from modbot.design.design import Design


@dataclass(frozen=True)
class Contact:
    """One ground contact: a foot (``leg``) or a tyre's lowest point (``wheel``), body-frame xy in metres."""

    port: int
    kind: str
    xy: tuple[float, float]

    @property
    def label(self) -> str:
        return f"{CATALOG.body.ports[self.port - 1].label} {self.kind} (port {self.port})"


def foot_home(port: int, hip_offset: float = 0.0) -> np.ndarray:
    """Nominal foot centre of a leg on ``port`` in the body frame (x, y, z): lower link vertical, upper link
    level, the hip turned ``hip_offset`` rad counter-clockwise from pointing radially out."""
    leg, body = CATALOG.leg, CATALOG.body
    p = body.ports[port - 1]
    z = body.half_thickness + leg.shoulder_height - leg.lower_length
    if hip_offset == 0.0:  # the tripod's historical formula, kept so its foot targets stay bit for bit
        reach = body.port_radius + leg.upper_length
        return np.array([reach * math.cos(p.angle), reach * math.sin(p.angle), z])
    a = p.angle + hip_offset
    return np.array([p.x + leg.upper_length * math.cos(a), p.y + leg.upper_length * math.sin(a), z])


def wheel_contact(port: int) -> np.ndarray:
    """Where a wheel on ``port`` touches the ground (body-frame xy): below the axle centre, which sits
    ``axle_offset`` out along the steer frame's x axis, itself the port direction turned by the forward steer."""
    wheel, p = CATALOG.wheel, CATALOG.body.ports[port - 1]
    a = p.angle + p.forward_steer
    return np.array([p.x + wheel.axle_offset * math.cos(a), p.y + wheel.axle_offset * math.sin(a)])


def contacts(design: Design, hip_offsets: dict[int, float] | None = None,
             lifted: frozenset[int] | set[int] = frozenset()) -> list[Contact]:
    """The ground contacts of ``design`` in port order, leaving out the legs on the ports in ``lifted``."""
    hip_offsets = hip_offsets or {}
    out = []
    for node in design.modules:
        if node.type == "leg" and node.port not in lifted:
            xy = foot_home(node.port, hip_offsets.get(node.port, 0.0))[:2]
            out.append(Contact(node.port, "leg", (float(xy[0]), float(xy[1]))))
        elif node.type == "wheel":
            xy = wheel_contact(node.port)
            out.append(Contact(node.port, "wheel", (float(xy[0]), float(xy[1]))))
    return out


def _leg_masses(port: int, hip_offset: float) -> list[tuple[float, np.ndarray]]:
    """(mass, body-frame xy) of a standing leg's three links, as ``urdf.leg_parts`` lumps them."""
    leg, p = CATALOG.leg, CATALOG.body.ports[port - 1]
    hip, shoulder, knee = (j.actuator for j in leg.joints)
    direction = np.array([math.cos(p.angle + hip_offset), math.sin(p.angle + hip_offset)])
    origin = np.array([p.x, p.y])
    upper = leg.link_mass + knee.mass
    upper_com = (leg.link_mass * leg.upper_length / 2 + knee.mass * leg.upper_length) / upper
    return [(hip.mass + leg.bracket_mass + shoulder.mass, origin),
            (upper, origin + upper_com * direction),
            (leg.link_mass + leg.foot_mass, origin + leg.upper_length * direction)]


def _wheel_masses(port: int) -> list[tuple[float, np.ndarray]]:
    wheel, p = CATALOG.wheel, CATALOG.body.ports[port - 1]
    steer, drive = (j.actuator for j in wheel.joints)
    a = p.angle + p.forward_steer
    direction = np.array([math.cos(a), math.sin(a)])
    origin = np.array([p.x, p.y])
    return [(steer.mass + wheel.bracket_mass + drive.mass, origin + wheel.axle_offset / 2 * direction),
            (wheel.wheel_mass, origin + wheel.axle_offset * direction)]


def centre_of_mass(design: Design, hip_offsets: dict[int, float] | None = None) -> np.ndarray:
    """Body-frame xy of the whole robot's centre of mass, standing."""
    hip_offsets = hip_offsets or {}
    masses = [(CATALOG.body.mass, np.array([CATALOG.body.com_x, 0.0]))]
    for node in design.modules:
        if node.type == "leg":
            masses += _leg_masses(node.port, hip_offsets.get(node.port, 0.0))
        else:
            masses += _wheel_masses(node.port)
    total = sum(m for m, _ in masses)
    return sum(m * xy for m, xy in masses) / total


def support_margin(points: np.ndarray | list, point: np.ndarray) -> float:
    """Signed distance (m) from ``point`` to the edge of the convex hull of ``points`` (N, 2): positive inside,
    negative outside. Fewer than three contacts, or contacts on one line, span no area: the margin is then minus
    the distance to the segment (or point) they span, so it is never positive."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    point = np.asarray(point, dtype=float)
    if len(pts) == 0:
        return -math.inf
    if len(pts) >= 3:
        try:
            hull = ConvexHull(pts)
        except QhullError:  # collinear contacts: fall through to the segment
            pass
        else:
            # Each facet row (nx, ny, c) has a unit normal pointing out: n·p + c is the signed distance outside.
            distances = hull.equations[:, :2] @ point + hull.equations[:, 2]
            inside = -float(distances.max())
            if inside >= 0:
                return inside
            return -_distance_to_polygon(pts[hull.vertices], point)
    return -_distance_to_segment_hull(pts, point)


def _distance_to_polygon(vertices: np.ndarray, point: np.ndarray) -> float:
    n = len(vertices)
    return min(_segment_distance(vertices[i], vertices[(i + 1) % n], point) for i in range(n))


def _distance_to_segment_hull(pts: np.ndarray, point: np.ndarray) -> float:
    """Distance to the hull of one point or of collinear points (a segment between the two farthest apart)."""
    if len(pts) == 1:
        return float(np.linalg.norm(point - pts[0]))
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    i, j = np.unravel_index(np.argmax(d), d.shape)
    return _segment_distance(pts[i], pts[j], point)


def _segment_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> float:
    ab = b - a
    length2 = float(ab @ ab)
    t = 0.0 if length2 == 0 else min(1.0, max(0.0, float((p - a) @ ab) / length2))
    return float(np.linalg.norm(p - (a + t * ab)))
