"""URDF generation from a design graph, with primitive geometry and the catalog's masses and limits.

Frames: the body link's origin is the plate's geometric centre, x forward, z up. A leg's hip joint sits on top of
the plate at its port; its frame is turned so that hip = π/2 points the leg radially outward. Shoulder and knee
turn about the leg's +y axis, so a positive shoulder angle pitches the upper link down and the knee at π/2 holds
the lower link vertical. A wheel hangs under the plate: its steer frame's x axis is radial at steer 0, and the
drive axle lies along that x axis, so at steer 0 the wheel rolls tangentially (turn-in-place), as on the hardware.

Actuated joints appear in the documented order: ports 1..6, then the module's joints (hip, shoulder, knee /
steer, drive). Names say where they belong: ``port3_leg_knee``, ``port2_wheel_drive``.

Composite links (actuator housing + bracket + tube) use one primitive's inertia with the link's total mass; the
error is small next to the body's and keeps the numbers easy to audit.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yourdfpy

from modbot.design.catalog import CATALOG, Catalog, Joint
from modbot.design.design import Design

GREY = yourdfpy.Material(name="plate", color=yourdfpy.Color(rgba=np.array([0.55, 0.57, 0.6, 1.0])))
RED = yourdfpy.Material(name="actuator", color=yourdfpy.Color(rgba=np.array([0.8, 0.15, 0.12, 1.0])))
DARK = yourdfpy.Material(name="link", color=yourdfpy.Color(rgba=np.array([0.15, 0.15, 0.17, 1.0])))
TYRE = yourdfpy.Material(name="tyre", color=yourdfpy.Color(rgba=np.array([0.08, 0.08, 0.08, 1.0])))
MATERIALS = [GREY, RED, DARK, TYRE]
ALONG_X = (0.0, math.pi / 2, 0.0)  # rpy that lays a z-axis cylinder along x
ALONG_Y = (math.pi / 2, 0.0, 0.0)  # rpy that lays a z-axis cylinder along y


def transform(xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    """4×4 homogeneous transform from a translation and URDF roll-pitch-yaw (fixed-axis XYZ)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    out = np.eye(4)
    out[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    out[:3, 3] = xyz
    # cos(90°) ≈ 6e-17 would be written in e-notation, which PyBullet's URDF parser rejects.
    return np.round(out, 12) + 0.0


def box_inertia(mass: float, size) -> np.ndarray:
    x, y, z = size
    return np.diag([mass * (y * y + z * z) / 12, mass * (x * x + z * z) / 12, mass * (x * x + y * y) / 12])


def cylinder_inertia(mass: float, radius: float, length: float, axis: str) -> np.ndarray:
    axial = mass * radius * radius / 2
    radial = mass * (3 * radius * radius + length * length) / 12
    return np.diag([axial if axis == a else radial for a in "xyz"])


def shape(kind: str, **dims) -> yourdfpy.Geometry:
    if kind == "box":
        return yourdfpy.Geometry(box=yourdfpy.Box(size=np.asarray(dims["size"], dtype=float)))
    if kind == "cylinder":
        return yourdfpy.Geometry(cylinder=yourdfpy.Cylinder(radius=dims["radius"], length=dims["length"]))
    return yourdfpy.Geometry(sphere=yourdfpy.Sphere(radius=dims["radius"]))


def part(name: str, geometry: yourdfpy.Geometry, material, xyz=(0, 0, 0), rpy=(0, 0, 0), collide: bool = True):
    """One primitive as a visual and (optionally) the matching collision."""
    origin = transform(xyz, rpy)
    visual = yourdfpy.Visual(name=name, origin=origin, geometry=geometry, material=material)
    collision = yourdfpy.Collision(name=name, origin=origin, geometry=geometry) if collide else None
    return visual, collision


def link(name: str, mass: float, inertia: np.ndarray, com=(0, 0, 0), parts=()) -> yourdfpy.Link:
    return yourdfpy.Link(
        name=name,
        inertial=yourdfpy.Inertial(origin=transform(com), mass=mass, inertia=inertia),
        visuals=[v for v, _ in parts],
        collisions=[c for _, c in parts if c is not None],
    )


def joint(name: str, spec: Joint, parent: str, child: str, xyz, rpy, axis) -> yourdfpy.Joint:
    limit = yourdfpy.Limit(effort=spec.torque_limit, velocity=spec.max_speed,
                           lower=None if spec.continuous else spec.lower,
                           upper=None if spec.continuous else spec.upper)
    return yourdfpy.Joint(
        name=name, type="continuous" if spec.continuous else "revolute", parent=parent, child=child,
        origin=transform(xyz, rpy), axis=np.asarray(axis, dtype=float), limit=limit,
        dynamics=yourdfpy.Dynamics(damping=spec.actuator.damping, friction=spec.actuator.friction))


def body_link(catalog: Catalog) -> yourdfpy.Link:
    body = catalog.body
    plate = part("plate", shape("box", size=body.size), GREY)
    return link("body", body.mass, np.diag(body.inertia), com=(body.com_x, 0, 0), parts=[plate])


def leg_parts(catalog: Catalog, port: int) -> tuple[list[yourdfpy.Link], list[yourdfpy.Joint]]:
    leg, body = catalog.leg, catalog.body
    p = body.ports[port - 1]
    hip, shoulder, knee = leg.joints
    prefix = f"port{port}_leg"
    act_hip, act_sh, act_kn = hip.actuator, shoulder.actuator, knee.actuator
    bracket = (0.06, 0.05, leg.shoulder_height)

    hip_mass = act_hip.mass + leg.bracket_mass + act_sh.mass
    hip_link = link(f"{prefix}_hip_link", hip_mass, box_inertia(hip_mass, bracket),
                    com=(0, 0, leg.shoulder_height / 2), parts=[
                        part("hip_actuator", shape("cylinder", radius=act_hip.radius, length=act_hip.length), RED,
                             xyz=(0, 0, act_hip.length / 2)),
                        part("shoulder_actuator", shape("cylinder", radius=act_sh.radius, length=act_sh.length),
                             RED, xyz=(0, 0, leg.shoulder_height), rpy=ALONG_Y, collide=False),
                    ])
    upper_mass = leg.link_mass + act_kn.mass
    upper_com = (leg.link_mass * leg.upper_length / 2 + act_kn.mass * leg.upper_length) / upper_mass
    upper_link = link(f"{prefix}_upper", upper_mass,
                      cylinder_inertia(upper_mass, leg.link_radius, leg.upper_length, "x"), com=(upper_com, 0, 0),
                      parts=[
                          part("upper_tube", shape("cylinder", radius=leg.link_radius, length=leg.upper_length),
                               DARK, xyz=(leg.upper_length / 2, 0, 0), rpy=ALONG_X),
                          part("knee_actuator", shape("cylinder", radius=act_kn.radius, length=act_kn.length), RED,
                               xyz=(leg.upper_length, 0, 0), rpy=ALONG_Y, collide=False),
                      ])
    lower_mass = leg.link_mass + leg.foot_mass
    lower_link = link(f"{prefix}_lower", lower_mass,
                      cylinder_inertia(lower_mass, leg.link_radius, leg.lower_length, "x"),
                      com=(leg.lower_length / 2, 0, 0), parts=[
                          part("lower_tube", shape("cylinder", radius=leg.link_radius,
                                                    length=leg.lower_length - leg.foot_radius),
                               DARK, xyz=((leg.lower_length - leg.foot_radius) / 2, 0, 0), rpy=ALONG_X),
                          part("foot", shape("sphere", radius=leg.foot_radius), TYRE, xyz=(leg.lower_length, 0, 0)),
                      ])
    joints = [
        joint(f"{prefix}_hip", hip, "body", hip_link.name, xyz=(p.x, p.y, body.half_thickness),
              rpy=(0, 0, p.angle - math.pi / 2), axis=(0, 0, 1)),
        joint(f"{prefix}_shoulder", shoulder, hip_link.name, upper_link.name, xyz=(0, 0, leg.shoulder_height),
              rpy=(0, 0, 0), axis=(0, 1, 0)),
        joint(f"{prefix}_knee", knee, upper_link.name, lower_link.name, xyz=(leg.upper_length, 0, 0),
              rpy=(0, 0, 0), axis=(0, 1, 0)),
    ]
    return [hip_link, upper_link, lower_link], joints


def wheel_parts(catalog: Catalog, port: int) -> tuple[list[yourdfpy.Link], list[yourdfpy.Joint]]:
    wheel, body = catalog.wheel, catalog.body
    p = body.ports[port - 1]
    steer, drive = wheel.joints
    prefix = f"port{port}_wheel"
    act_st, act_dr = steer.actuator, drive.actuator

    steer_mass = act_st.mass + wheel.bracket_mass + act_dr.mass
    drop = wheel.axle_drop
    steer_link = link(f"{prefix}_steer_link", steer_mass, box_inertia(steer_mass, (0.1, 0.05, drop)),
                      com=(wheel.axle_offset / 2, 0, -drop / 2), parts=[
                          part("steer_actuator", shape("cylinder", radius=act_st.radius, length=act_st.length), RED,
                               xyz=(0, 0, -act_st.length / 2)),
                          part("bracket", shape("box", size=(wheel.axle_offset, 0.04, 0.01)), DARK,
                               xyz=(wheel.axle_offset / 2, 0, -drop), collide=False),
                          part("drive_actuator", shape("cylinder", radius=act_dr.radius, length=act_dr.length), RED,
                               xyz=(wheel.axle_offset - wheel.width / 2 - act_dr.length / 2, 0, -drop), rpy=ALONG_X,
                               collide=False),
                      ])
    wheel_link = link(f"{prefix}_wheel", wheel.wheel_mass,
                      cylinder_inertia(wheel.wheel_mass, wheel.radius, wheel.width, "x"), parts=[
                          part("tyre", shape("cylinder", radius=wheel.radius, length=wheel.width), TYRE, rpy=ALONG_X),
                      ])
    joints = [
        joint(f"{prefix}_steer", steer, "body", steer_link.name, xyz=(p.x, p.y, -body.half_thickness),
              rpy=(0, 0, p.angle), axis=(0, 0, 1)),
        joint(f"{prefix}_drive", drive, steer_link.name, wheel_link.name, xyz=(wheel.axle_offset, 0, -drop),
              rpy=(0, 0, 0), axis=(1, 0, 0)),
    ]
    return [steer_link, wheel_link], joints


def build_urdf(design: Design, catalog: Catalog = CATALOG) -> yourdfpy.URDF:
    links, joints = [body_link(catalog)], []
    for node in design.modules:
        make = leg_parts if node.type == "leg" else wheel_parts
        module_links, module_joints = make(catalog, node.port)
        links += module_links
        joints += module_joints
    robot = yourdfpy.Robot(name=f"modbot_{design.to_string()}", links=links, joints=joints, materials=MATERIALS)
    return yourdfpy.URDF(robot=robot, load_meshes=False)


def actuated_joint_names(design: Design, catalog: Catalog = CATALOG) -> list[str]:
    """The documented joint order: ports 1..6, joints within a module in catalog order."""
    return [f"port{n.port}_{n.type}_{j.name}" for n in design.modules for j in catalog.module(n.type).joints]


def urdf_string(design: Design, catalog: Catalog = CATALOG) -> str:
    """The design's URDF as indented XML, one element per line (readable in an editor and in diffs)."""
    from lxml import etree

    # yourdfpy's write_xml_string drops keyword arguments (it passes them positionally), so indent here.
    return etree.tostring(build_urdf(design, catalog).write_xml(), xml_declaration=True, encoding="utf-8",
                          pretty_print=True).decode()


def write_urdf(design: Design, path: str | Path, catalog: Catalog = CATALOG) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(urdf_string(design, catalog))
    return path


def total_mass(design: Design, catalog: Catalog = CATALOG) -> float:
    """Mass the URDF must carry: body plus each module's links."""
    per_module = {
        "leg": sum(j.actuator.mass for j in catalog.leg.joints) + catalog.leg.bracket_mass
        + 2 * catalog.leg.link_mass + catalog.leg.foot_mass,
        "wheel": sum(j.actuator.mass for j in catalog.wheel.joints) + catalog.wheel.bracket_mass
        + catalog.wheel.wheel_mass,
    }
    return catalog.body.mass + sum(per_module[n.type] for n in design.modules)
