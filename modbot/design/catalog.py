"""The module catalog: geometry, masses and actuator limits of the real robot's body, legs and wheels.

All numbers come from the HEBI X-series hardware the paper used (its X5 and X8 actuator data sheets and the paper's
robot description).
Lengths are in metres, masses in kg, angles in radians, torques in N·m, speeds in rad/s.
This is the only place these numbers live; URDF generation, simulation and controllers read them from here.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class Actuator(Frozen):
    name: str = Field(description="HEBI model name, e.g. X8-9")
    mass: float = Field(gt=0, description="housing mass, kg")
    peak_torque: float = Field(gt=0, description="peak (stall) torque, N·m")
    continuous_torque: float = Field(gt=0, description="rated continuous torque (the number in the name), N·m")
    max_speed: float = Field(gt=0, description="no-load speed, rad/s")
    damping: float = Field(ge=0, description="viscous joint damping, N·m·s/rad")
    friction: float = Field(ge=0, description="Coulomb joint friction, N·m")
    radius: float = Field(gt=0, description="collision cylinder radius, m")
    length: float = Field(gt=0, description="collision cylinder length, m")

    @property
    def torque_limit(self) -> float:
        """The most torque the actuator ever gives (at stall): the URDF's effort limit."""
        return self.peak_torque

    def available_torque(self, speed, target):
        """Torque the actuator can give at joint ``speed`` (rad/s) while driving towards the velocity ``target``;
        numpy arrays or floats. See :func:`available_torque`."""
        return available_torque(self.peak_torque, self.max_speed, speed, target)


def available_torque(peak, no_load_speed, speed, target):
    """The torque–speed line of a HEBI X-series actuator (a DC motor behind a gearbox, at its voltage limit).

    Driving the joint the way it already turns, the torque falls linearly with speed from ``peak`` at stall to
    zero at ``no_load_speed``: the motor's back-EMF eats the voltage, as HEBI documents (an X8-9 cannot give its
    9 N·m at 30 RPM). Braking -- the velocity ``target`` is against the motion, or slower than the speed by more
    than 5 % of the no-load speed, so the velocity loop pushes against the motion -- and at standstill, the current
    limit caps it at ``peak``. At the target speed the loop pushes with the motion (against friction, damping and
    load), so that counts as driving. Element-wise on numpy arrays or floats."""
    speed = np.asarray(speed, dtype=float)
    towards = np.asarray(target, dtype=float) - speed
    braking = towards * np.sign(speed) < -BRAKING_MARGIN * np.asarray(no_load_speed)
    falloff = np.clip(1.0 - np.abs(speed) / no_load_speed, 0.0, 1.0)
    return np.where(braking, peak, peak * falloff)


BRAKING_MARGIN = 0.05  # of the no-load speed: a velocity error below it is the loop holding speed, not braking
MIN_FORCE_SHARE = 1e-4
APPROACH = 0.5  # share of the velocity error a motor closes in one physics sub-step while driving


def motor_command(peak, no_load_speed, speed, target):
    """One physics sub-step's velocity-motor command ``(sub-step target, force bound)`` that keeps the joint on
    or under its torque–speed line.

    A velocity motor in PyBullet is a constraint that reaches its target within the sub-step if the force bound
    lets it. Bounding the force by the line at the *current* speed alone chatters: from a slow start it gets a
    large bound, jumps to the target in one sub-step, finds no torque left there, falls back under load (a leg
    carrying the body loses its speed within one sub-step), and so on, every other sub-step at a torque the line
    does not allow at the speed it ends at. So each sub-step aims part of the way (``APPROACH``) from the current
    speed to the target, bounded by the line's torque at that sub-step target: if the joint gets there, its
    torque was what the line allows at its new speed; if the load holds it back, it is slower and the bound is
    below the line. An unloaded joint still closes half its velocity error per sub-step; a loaded one settles
    where the line meets the load. Slowing down without reversing is braking: the current limit, the peak, aimed
    at the target itself.

    Sequences of floats in, lists out: it runs for every joint at every physics sub-step, where a loop over plain
    floats costs half of what the same formula on numpy arrays does (and gives the same figures to the bit)."""
    margin = BRAKING_MARGIN * APPROACH
    targets, forces = [], []
    for p, n, v, u in zip(peak, no_load_speed, speed, target):
        step_target = v + APPROACH * (u - v)
        step_speed = abs(step_target)
        # A joint turning at or past its no-load speed is being driven by its load (the motor alone cannot get
        # there): the back-EMF exceeds the supply and the motor brakes, up to the current limit, as when the loop
        # slows down.
        if step_target * v > 0 and (step_speed < abs(v) - margin * n or abs(v) >= n):
            # Braking aims straight at the target (or at standstill, if the target is the other way), so that a
            # joint dragged faster than its command is held to it with the full current, not let off half way.
            targets.append(u if u * v > 0 else 0.0)
            forces.append(p)
        else:
            targets.append(step_target)
            # PyBullet stops updating a motor's reported torque at a zero force bound: keep a token one (1e-4 of
            # peak).
            forces.append(p * min(max(1.0 - step_speed / n, MIN_FORCE_SHARE), 1.0))
    return targets, forces


# Peak (stall) torque, continuous torque and no-load speed from robot-modules.md (HEBI X-series data).
X5_9 = Actuator(name="X5-9", mass=0.36, peak_torque=13.0, continuous_torque=9.0, max_speed=1.47, damping=0.1,
                friction=0.1, radius=0.035, length=0.025)
X8_9 = Actuator(name="X8-9", mass=0.48, peak_torque=20.0, continuous_torque=9.0, max_speed=3.14, damping=0.5,
                friction=0.5, radius=0.035, length=0.04)
X8_16 = Actuator(name="X8-16", mass=0.50, peak_torque=38.0, continuous_torque=16.0, max_speed=1.57, damping=0.5,
                 friction=0.5, radius=0.035, length=0.04)
X8_3 = Actuator(name="X8-3", mass=0.46, peak_torque=7.0, continuous_torque=3.0, max_speed=8.80, damping=0.5,
                friction=0.5, radius=0.035, length=0.04)


class Joint(Frozen):
    name: str = Field(description="joint role inside its module, e.g. hip")
    actuator: Actuator
    lower: float = Field(description="lower position limit, rad (-inf for a continuous joint)")
    upper: float = Field(description="upper position limit, rad (+inf for a continuous joint)")
    nominal: float = Field(description="centre / standing position, rad")

    @property
    def continuous(self) -> bool:
        return math.isinf(self.lower) and math.isinf(self.upper)

    @property
    def max_speed(self) -> float:
        return self.actuator.max_speed

    @property
    def torque_limit(self) -> float:
        return self.actuator.torque_limit


class Port(Frozen):
    index: int = Field(ge=1, le=6, description="port number, 1..6 counter-clockwise from front-left")
    label: str = Field(description="FL, ML, RL, RR, MR or FR")
    angle: float = Field(description="direction of the port from the body centre, rad (0 = +x forward)")
    x: float = Field(description="port position on the plate, m")
    y: float = Field(description="port position on the plate, m")
    mirror: int = Field(ge=1, le=6, description="the port's left-right twin")

    @property
    def forward_steer(self) -> float:
        """Steer angle at which a wheel on this port rolls along the body's x axis (at steer 0 its axle is radial,
        so it rolls tangentially): 0 on the middle ports, ±π/3 on the corners."""
        steer = (math.pi / 2 - self.angle + math.pi) % math.pi  # the axle must point along ±y
        return steer - math.pi if steer > math.pi / 2 else steer


class Body(Frozen):
    size: tuple[float, float, float] = Field(description="plate extent x (forward), y, z, m")
    mass: float = Field(gt=0, description="kg, battery included")
    inertia: tuple[float, float, float] = Field(description="principal inertia ixx, iyy, izz, kg·m²")
    com_x: float = Field(description="centre of mass offset along x from the plate centre, m")
    port_radius: float = Field(gt=0, description="ports lie on a circle of this radius, m")
    ports: tuple[Port, ...]
    friction: float = Field(gt=0, description="lateral contact friction of the plate")

    @property
    def half_thickness(self) -> float:
        return self.size[2] / 2


class Leg(Frozen):
    kind: Literal["leg"] = "leg"
    joints: tuple[Joint, Joint, Joint] = Field(description="hip (vertical axis), shoulder, knee (horizontal axes)")
    shoulder_height: float = Field(description="shoulder axis above the plate top, m")
    upper_length: float = Field(gt=0, description="shoulder to knee, m")
    lower_length: float = Field(gt=0, description="knee to foot centre, m")
    link_radius: float = Field(gt=0, description="collision radius of the link tubes, m")
    link_mass: float = Field(gt=0, description="each of the two links, kg")
    bracket_mass: float = Field(gt=0, description="hip bracket, kg")
    foot_radius: float = Field(gt=0, description="spherical foot, m")
    foot_mass: float = Field(gt=0, description="kg")
    foot_friction: float = Field(gt=0)


class Wheel(Frozen):
    kind: Literal["wheel"] = "wheel"
    joints: tuple[Joint, Joint] = Field(description="steer (vertical axis), drive (continuous, along the axle)")
    axle_drop: float = Field(description="axle below the plate bottom, m")
    axle_offset: float = Field(description="axle centre radially outward of the steer axis at steer 0, m")
    radius: float = Field(gt=0, description="wheel radius, m")
    width: float = Field(gt=0, description="wheel width, m")
    wheel_mass: float = Field(gt=0, description="kg")
    bracket_mass: float = Field(gt=0, description="steer bracket, kg")
    friction: float = Field(gt=0, description="lateral contact friction")
    anisotropic_friction: tuple[float, float, float] = Field(description="PyBullet anisotropic friction scales")


class Catalog(Frozen):
    body: Body
    leg: Leg
    wheel: Wheel
    ground_friction: float = Field(gt=0)

    def standing_angles(self, kind: str, port: int) -> tuple[float, ...]:
        """Joint angles of a module standing on ``port``: the joints' nominal angles, except that a wheel is
        steered to roll along +x (``Port.forward_steer``), as a car's wheels point ahead when it is parked."""
        if kind == "wheel":
            return (self.body.ports[port - 1].forward_steer, self.wheel.joints[1].nominal)
        return tuple(j.nominal for j in self.module(kind).joints)

    def module(self, kind: str) -> Leg | Wheel:
        if kind == "leg":
            return self.leg
        if kind == "wheel":
            return self.wheel
        raise KeyError(f"unknown module type {kind!r}; known: leg, wheel")


def _ports(radius: float) -> tuple[Port, ...]:
    labels = ("FL", "ML", "RL", "RR", "MR", "FR")
    mirrors = (6, 5, 4, 3, 2, 1)
    out = []
    for i, label in enumerate(labels):
        angle = math.radians(30 + 60 * i)
        out.append(Port(index=i + 1, label=label, angle=angle, x=radius * math.cos(angle),
                        y=radius * math.sin(angle), mirror=mirrors[i]))
    return tuple(out)


CATALOG = Catalog(
    body=Body(size=(0.38, 0.42, 0.0095), mass=3.4, inertia=(0.02, 0.02, 0.05), com_x=-0.02,
              port_radius=0.176, ports=_ports(0.176), friction=1.2),
    leg=Leg(
        joints=(
            Joint(name="hip", actuator=X8_9, lower=math.pi / 6, upper=5 * math.pi / 6, nominal=math.pi / 2),
            Joint(name="shoulder", actuator=X8_16, lower=-math.pi / 4, upper=math.pi / 4, nominal=0.0),
            Joint(name="knee", actuator=X5_9, lower=math.pi / 4, upper=3 * math.pi / 4, nominal=math.pi / 2),
        ),
        # Chosen so that at the joint centres the foot is 0.45 m from the body centre and its sole 0.19 m
        # below the body origin, as measured on the hardware.
        shoulder_height=0.08, upper_length=0.275, lower_length=0.255, link_radius=0.016, link_mass=0.38,
        bracket_mass=0.215, foot_radius=0.02, foot_mass=0.015, foot_friction=1.2,
    ),
    wheel=Wheel(
        joints=(
            Joint(name="steer", actuator=X5_9, lower=-math.pi / 3, upper=math.pi / 3, nominal=0.0),
            Joint(name="drive", actuator=X8_9, lower=-math.inf, upper=math.inf, nominal=0.0),
        ),
        axle_drop=0.086, axle_offset=0.08, radius=0.105, width=0.025, wheel_mass=0.5, bracket_mass=0.21,
        friction=1.0, anisotropic_friction=(0.8, 0.8, 1.6),
    ),
    ground_friction=0.8,
)
