"""The paper's hand-made baseline: an alternating tripod gait for legs and differential drive for wheels, and the
same two-group gait for every other design (``modbot.design.gait_plan`` picks the family: a trot for four legs,
a pentapod gait for five, legs plus wheels, differential drive, or "cannot walk").

On a hexapod, ports 1, 3, 5 and ports 2, 4, 6 alternate stance and swing; other designs alternate the two leg
groups of their plan, each foot's home turned by the plan's hip offset.
Each foot follows a Cartesian path in the body frame (a straight stance stroke along x on the ground, a raised
half-sine swing back) that analytic inverse kinematics turns into joint targets. Wheels steer to roll along x (the
middle ports at steer 0, the corners at ±π/3, as a car's wheels would sit) and are driven at the gait's ground
speed. Both steer toward heading 0 from the observed yaw: feet add a rotation to their stroke and wheels a speed
difference between the sides (skid steering). Joint velocity commands are those that reach the next target in
one control period, clipped to each joint's speed limit.

What limits it: the wheels' drive actuator (X8-9, 3.14 rad/s → 0.33 m/s ground speed) caps the common ground
speed; it is blind, so risers taller than the swing lift stop the feet.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from modbot.design.catalog import CATALOG
from modbot.design.design import Design
from modbot.design.gait_plan import GaitPlan, plan_gait
from modbot.design.support import foot_home
from modbot.sim.layout import CONTROL_DT


class CannotWalkError(ValueError):
    """The design has no hand-made gait: the message says why (from its gait plan)."""


class CannotWalkController:
    """The baseline on a design that cannot walk: it holds every joint still and says why in ``reason``, so that
    tools which must control any design (the studio) keep running; the evaluation protocol refuses such designs
    instead (``modbot.evaluate``)."""

    name = "tripod"
    family = "none"

    def __init__(self, design: Design, reason: str):
        self.design, self.reason = design, reason
        self._zeros = np.zeros(design.num_joints)

    def reset(self, seed: int | None = None) -> None:
        pass

    def act(self, state: np.ndarray, heightmap: np.ndarray | None = None) -> np.ndarray:
        return self._zeros.copy()


class TripodConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    speed: float = Field(0.30, gt=0, description="commanded forward ground speed, m/s (wheels top out at 0.33)")
    period: float = Field(1.0, gt=0, description="gait cycle (one stance + one swing), s")
    lift: float = Field(0.06, ge=0, description="foot lift at mid-swing, m")
    duty: float = Field(0.5, ge=0.5, lt=1.0, description="share of the cycle a foot is in stance: 0.5 alternates "
                        "the two groups; more overlaps their stances, so that only one group swings at a time "
                        "and for a shorter while")
    stance_depth: float = Field(0.0, description="extra foot depth below nominal during stance, m")
    yaw_gain: float = Field(1.0, ge=0, description="turn rate per radian of heading error, 1/s")
    max_turn: float = Field(0.4, ge=0, description="turn rate limit, rad/s")
    tracking_gain: float = Field(1.0, gt=0, description="fraction of the joint error closed per control step")


class TripodController:
    name = "tripod"

    def __init__(self, design: Design, control_dt: float = CONTROL_DT, config: TripodConfig | None = None,
                 plan: GaitPlan | None = None):
        self.design = design
        self.dt = control_dt
        self.plan = plan or plan_gait(design)
        if not self.plan.walks:
            raise CannotWalkError(f"design {design.to_string()} cannot walk: {self.plan.reason}")
        # The plan's own settings (e.g. a pentapod's shorter, higher stride) unless the caller set that field.
        config = config or TripodConfig()
        timing = {name: value for name, value in self.plan.settings if name not in config.model_fields_set}
        self.config = config.model_copy(update=timing) if timing else config
        self.family = self.plan.family
        leg, body = CATALOG.leg, CATALOG.body
        self._shoulder_z = body.half_thickness + leg.shoulder_height
        self._leg_speeds = np.array([j.max_speed for j in leg.joints])
        self._feet = {}  # port -> nominal foot centre in the body frame
        self._phase = {}  # port -> where in the cycle its stance starts
        for node in design.modules:
            if node.type == "leg":
                self._feet[node.port] = foot_home(node.port, self.plan.hip_offsets.get(node.port, 0.0))
                self._phase[node.port] = self.plan.phase_offset(node.port)
        self.t = 0.0

    def reset(self, seed: int | None = None) -> None:
        self.t = 0.0

    # --- legs -------------------------------------------------------------------------------------------------
    def _foot_target(self, port: int, t: float, turn: float) -> np.ndarray:
        cfg = self.config
        phase = (t / cfg.period + self._phase[port]) % 1.0
        home = self._feet[port]
        duty = cfg.duty
        stance_time = cfg.period * duty
        # Stroke: displacement of a stance foot relative to the body over its stance (moves back, counter-turns).
        stroke = -stance_time * (np.array([cfg.speed, 0.0]) + turn * np.array([-home[1], home[0]]))
        if phase < duty:  # stance: the foot starts ahead of home and ends behind it
            s = phase / duty
            xy = home[:2] - stroke / 2 + stroke * s
            z = home[2] - cfg.stance_depth
        else:  # swing: back to the front along a half-sine
            s = (phase - duty) / (1.0 - duty)
            xy = home[:2] + stroke / 2 - stroke * s
            z = home[2] + cfg.lift * math.sin(math.pi * s)
        return np.array([xy[0], xy[1], z])

    def _leg_ik(self, port: int, foot: np.ndarray) -> np.ndarray:
        leg, body = CATALOG.leg, CATALOG.body
        p = body.ports[port - 1]
        dx, dy = foot[0] - p.x, foot[1] - p.y
        hip = math.atan2(dy, dx) - (p.angle - math.pi / 2)
        hip = (hip + math.pi) % (2 * math.pi) - math.pi
        rho = math.hypot(dx, dy)
        depth = self._shoulder_z - foot[2]
        l1, l2 = leg.upper_length, leg.lower_length
        cos_knee = (rho * rho + depth * depth - l1 * l1 - l2 * l2) / (2 * l1 * l2)
        knee = math.acos(max(-1.0, min(1.0, cos_knee)))
        shoulder = math.atan2(depth, rho) - math.atan2(l2 * math.sin(knee), l1 + l2 * math.cos(knee))
        return np.array([hip, shoulder, knee])

    # --- wheels -----------------------------------------------------------------------------------------------
    def _wheel_targets(self, port: int, turn: float) -> tuple[float, float]:
        p = CATALOG.body.ports[port - 1]
        steer = p.forward_steer
        ground_speed = self.config.speed - turn * p.y
        direction = math.copysign(1.0, math.sin(p.angle + steer))
        return steer, direction * ground_speed / CATALOG.wheel.radius

    # --- control ----------------------------------------------------------------------------------------------
    def act(self, state: np.ndarray, heightmap: np.ndarray | None = None) -> np.ndarray:
        cfg = self.config
        yaw = state[5]
        turn = float(np.clip(-cfg.yaw_gain * yaw, -cfg.max_turn, cfg.max_turn))
        t_next = self.t + self.dt
        out = []
        k = 12  # module states start after the body's
        for node in self.design.modules:
            if node.type == "leg":
                q = state[k:k + 3]
                target = self._leg_ik(node.port, self._foot_target(node.port, t_next, turn))
                out.append(cfg.tracking_gain * (target - q) / self.dt / self._leg_speeds)
                k += 6
            else:
                steer_now = state[k]
                steer, drive = self._wheel_targets(node.port, turn)
                steer_joint, drive_joint = CATALOG.wheel.joints
                out.append(np.array([cfg.tracking_gain * (steer - steer_now) / self.dt / steer_joint.max_speed,
                                     drive / drive_joint.max_speed]))
                k += 3
        self.t = t_next
        return np.clip(np.concatenate(out), -1.0, 1.0)
