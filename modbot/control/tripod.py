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

``sighted=true`` is not the paper's baseline but a demonstrator for fine-tuning: the same stroke and timing, with
the legs reading the heightmap (each stance foot at the height of its foothold, each swing ``lift`` above the
highest ground on its way, landing past a riser's edge rather than against it).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from modbot.design.catalog import CATALOG
from modbot.design.design import Design
from modbot.design.gait_plan import GaitPlan, plan_gait
from modbot.design.support import foot_home, wheel_contact
from modbot.sim.layout import CONTROL_DT
from modbot.terrain.heightmap import HEIGHTMAP_EXTENT, HEIGHTMAP_POINTS, HEIGHTMAP_SPACING


def ground_below(heightmap: np.ndarray, xy: np.ndarray) -> float:
    """Terrain height minus body z (m) at body-frame ``xy``: bilinear in the heading-aligned 21 × 21 heightmap,
    its edge value beyond it (``modbot.terrain.heightmap``; the body's roll and pitch are ignored)."""
    g = np.clip((np.asarray(xy, dtype=float) + HEIGHTMAP_EXTENT / 2) / HEIGHTMAP_SPACING, 0, HEIGHTMAP_POINTS - 1)
    i, j = np.minimum(np.floor(g).astype(int), HEIGHTMAP_POINTS - 2)
    fx, fy = g[0] - i, g[1] - j
    h = heightmap
    near = (1 - fy) * h[i, j] + fy * h[i, j + 1]
    far = (1 - fy) * h[i + 1, j] + fy * h[i + 1, j + 1]
    return float((1 - fx) * near + fx * far)


EDGE_AHEAD = 0.08  # m: a sighted foot planned to land closer than this before a riser lands past its edge instead
EDGE_CLEARANCE = 0.06  # m: how far past the edge it lands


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
    sighted: bool = Field(False, description="read the heightmap: each foot stands at the height of the ground "
                          "it landed on and swings ``lift`` above the highest ground on its way, forward mostly "
                          "while up; the body keeps its standing height above the mean foothold")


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
        self._wheels = [node.port for node in design.modules if node.type == "wheel"]
        self.t = 0.0
        self._footholds: dict[int, float] = {}  # sighted: port -> world z of the ground its foot last landed on
        self._swinging: dict[int, bool] = {}
        self._steps: dict[int, float] = {}  # sighted: port -> how far past the plan (x, m) its foot last landed

    def reset(self, seed: int | None = None) -> None:
        self.t = 0.0
        self._footholds, self._swinging, self._steps = {}, {}, {}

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

    def _sighted_foot_targets(self, t: float, turn: float, body_z: float, heightmap: np.ndarray) -> dict:
        """Every leg's foot target (body frame) for the sighted gait: the blind gait's stroke and
        timing, with each stance foot at the height of its foothold (latched when it lands) relative to the mean
        ground under the robot's feet and wheels, so that the body keeps its standing height and stays level; a
        swinging foot rises ``lift`` above the highest ground between lift-off and landing, moves forward mostly
        while up, and lands beyond a riser edge rather than just short of it, where the shin would catch on it."""
        cfg = self.config
        duty = cfg.duty
        stance_time = cfg.period * duty

        def ground(xy: np.ndarray) -> float:  # world z of the ground below a foot target
            return body_z + ground_below(heightmap, xy)

        phases, strokes = {}, {}
        for port, home in self._feet.items():
            phases[port] = (t / cfg.period + self._phase[port]) % 1.0
            strokes[port] = -stance_time * (np.array([cfg.speed, 0.0]) + turn * np.array([-home[1], home[0]]))
            if port not in self._footholds:
                self._footholds[port], self._steps[port] = ground(home[:2]), 0.0
                self._swinging[port] = phases[port] >= duty
        for port, home in self._feet.items():  # a foot that has just landed takes the ground below it
            if phases[port] < duty and self._swinging[port]:
                step = self._step_past_edge(home[:2] - strokes[port] / 2, ground)
                self._steps[port] = step
                self._footholds[port] = ground(home[:2] - strokes[port] / 2 + np.array([step, 0.0]))
            self._swinging[port] = phases[port] >= duty
        reference = float(np.mean(list(self._footholds.values()) + [ground(wheel_contact(p)) for p in self._wheels]))
        out = {}
        for port, home in self._feet.items():
            stroke, phase = strokes[port], phases[port]
            front, back = home[:2] - stroke / 2, home[:2] + stroke / 2
            z_from = home[2] + self._footholds[port] - reference
            if phase < duty:
                xy = front + (back - front) * (phase / duty) + np.array([self._steps[port], 0.0])
                out[port] = np.array([xy[0], xy[1], z_from - cfg.stance_depth])
                continue
            lift_off = back + np.array([self._steps[port], 0.0])
            landing = front + np.array([self._step_past_edge(front, ground), 0.0])
            s = (phase - duty) / (1.0 - duty)
            u = min(1.0, max(0.0, (s - 0.25) / 0.6))
            u = u * u * (3 - 2 * u)
            xy = lift_off + (landing - lift_off) * u
            z_to = home[2] + ground(landing) - reference
            highest = max(ground(lift_off + (landing - lift_off) * k / 4) for k in range(5))
            apex = max(z_from, z_to, home[2] + highest - reference) + cfg.lift
            base = z_from + (z_to - z_from) * u
            out[port] = np.array([xy[0], xy[1], base + (apex - base) * min(1.0, 3.0 * math.sin(math.pi * s))])
        return out

    @staticmethod
    def _step_past_edge(landing: np.ndarray, ground) -> float:
        """How much further forward (m) a foot lands than planned: past the edge of a rise of over 3 cm that
        begins within ``EDGE_AHEAD`` in front of the planned spot (the heightmap's 7.5 cm spacing blurs the edge:
        it is taken where the ground has risen half way), else 0."""
        below = ground(landing - np.array([0.05, 0.0]))
        above = ground(landing + np.array([EDGE_AHEAD + 0.08, 0.0]))
        if above - below < 0.03:
            return 0.0
        for dx in np.arange(-0.03, EDGE_AHEAD + 0.005, 0.01):
            if ground(landing + np.array([dx, 0.0])) - below > 0.5 * (above - below):
                return float(dx + EDGE_CLEARANCE)
        return 0.0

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
        feet = None
        if cfg.sighted:
            if heightmap is None:
                raise ValueError("controller tripod:sighted=true: needs the heightmap, got none")
            feet = self._sighted_foot_targets(t_next, turn, float(state[2]), np.asarray(heightmap))
        out = []
        k = 12  # module states start after the body's
        for node in self.design.modules:
            if node.type == "leg":
                q = state[k:k + 3]
                foot = feet[node.port] if feet is not None else self._foot_target(node.port, t_next, turn)
                target = self._leg_ik(node.port, foot)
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
