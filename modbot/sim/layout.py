"""The documented layout of states, observations and actions, per module and for a whole design.

A design's full state vector is the body state followed by each module's state, in port order (1..6, empty ports
skipped). Actions follow the same module order. Units: metres, radians, seconds.

Body state (12): x, y, z (world position of the body's centre-of-mass frame), roll, pitch, yaw (world, ZYX Euler),
    vx, vy, vz (world linear velocity), wx, wy, wz (angular velocity in the body frame, as an IMU measures it).
Leg state (6): hip, shoulder, knee angles, then their velocities.
Wheel state (3): steer angle, steer velocity, drive velocity (the drive angle is irrelevant and not kept).
Leg action (3): hip, shoulder, knee velocity targets; wheel action (2): steer, drive velocity targets.
Each action is a fraction of the joint's max speed, in [-1, 1].

The observation function (see ``observation.py``) drops x, y, yaw and the linear velocity from the body state,
leaving roll, pitch, wx, wy, wz (5) plus the heightmap; module observations equal their states.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from modbot.design.design import Design

CONTROL_DT = 1 / 12  # s: one control step, the paper's 12 Hz; states and actions are sampled at it
BODY_STATE = ("x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz", "wx", "wy", "wz")
LEG_STATE = ("hip", "shoulder", "knee", "d_hip", "d_shoulder", "d_knee")
WHEEL_STATE = ("steer", "d_steer", "d_drive")
STATE_FIELDS = {"body": BODY_STATE, "leg": LEG_STATE, "wheel": WHEEL_STATE}
ACTION_FIELDS = {"leg": ("hip", "shoulder", "knee"), "wheel": ("steer", "drive")}
BODY_OBS = ("roll", "pitch", "wx", "wy", "wz")
BODY_OBS_INDEX = tuple(BODY_STATE.index(f) for f in BODY_OBS)


def heading(state) -> float:
    """The body's yaw in a design's state vector, wrapped to [-π, π]: 0 faces +x, where distance is measured."""
    yaw = float(state[BODY_STATE.index("yaw")])
    return math.atan2(math.sin(yaw), math.cos(yaw))


def state_size(node_type: str) -> int:
    return len(STATE_FIELDS[node_type])


def action_size(node_type: str) -> int:
    return len(ACTION_FIELDS.get(node_type, ()))


@dataclass(frozen=True)
class DesignLayout:
    """Where each node's state and action live inside a design's flat vectors."""

    design: Design
    state_slices: tuple[slice, ...]
    action_slices: tuple[slice, ...]

    @classmethod
    def of(cls, design: Design) -> DesignLayout:
        states, actions = [], []
        s = a = 0
        for node in design.nodes:
            n = state_size(node.type)
            states.append(slice(s, s + n))
            s += n
            m = action_size(node.type)
            actions.append(slice(a, a + m))
            a += m
        return cls(design, tuple(states), tuple(actions))

    @property
    def state_dim(self) -> int:
        return self.state_slices[-1].stop

    @property
    def action_dim(self) -> int:
        return self.action_slices[-1].stop
