"""Small differentiable geometry helpers on body states (``modbot.sim.layout`` body order)."""

from __future__ import annotations

import torch
from torch import Tensor

X, Y, Z, ROLL, PITCH, YAW, VX, VY, VZ, WX, WY, WZ = range(12)


def wrap_angle(a: Tensor) -> Tensor:
    """Angle(s) to (-pi, pi], differentiable everywhere (gradient 1)."""
    return torch.atan2(torch.sin(a), torch.cos(a))


def world_to_yaw(vec: Tensor, yaw: Tensor) -> Tensor:
    """Rotate ``(..., 3)`` world vectors into the yaw-only (heading) frame: ``R_z(-yaw) v``."""
    c, s = torch.cos(yaw), torch.sin(yaw)
    x, y, z = vec.unbind(-1)
    return torch.stack([c * x + s * y, -s * x + c * y, z], -1)


def yaw_to_world(vec: Tensor, yaw: Tensor) -> Tensor:
    """Inverse of :func:`world_to_yaw`: ``R_z(yaw) v``."""
    c, s = torch.cos(yaw), torch.sin(yaw)
    x, y, z = vec.unbind(-1)
    return torch.stack([c * x - s * y, s * x + c * y, z], -1)


def face_forward(states: Tensor) -> Tensor:
    """Full design states ``(..., S)`` turned about the vertical through the body to heading 0 (+x): yaw set to 0
    and the world linear velocity rotated with the body. Roll, pitch, body-frame angular velocity and joints are
    unchanged, so on terrain that varies only along x (stairs, curbs) the turned state is as physical as the
    original; on flat ground the dynamics are exactly the same."""
    return turn_to_heading(states, torch.zeros_like(states[..., YAW]))


def turn_to_heading(states: Tensor, heading: Tensor) -> Tensor:
    """:func:`face_forward` to any heading: ``states`` turned so their yaw is ``heading`` (rad, shaped like the
    batch), the world linear velocity turned with the body."""
    out = states.clone()
    body_frame_velocity = world_to_yaw(states[..., VX:VZ + 1], states[..., YAW])
    out[..., VX:VZ + 1] = yaw_to_world(body_frame_velocity, heading)
    out[..., YAW] = heading
    return out
