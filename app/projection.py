"""3. Camera maths: project a world point to a client's canvas pixels, to aim automated 3D clicks.

viser reports each client's camera as ``P_world = R(wxyz) p_camera + position`` with OpenCV axes (+z looks
forward, +x right, +y down), a vertical field of view ``fov`` (radians) and the canvas size in CSS pixels.
"""

from __future__ import annotations

import math

import numpy as np


def quat_to_matrix(wxyz) -> np.ndarray:
    w, x, y, z = (float(v) for v in wxyz)
    n = math.sqrt(w * w + x * x + y * y + z * z) or 1.0
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def project(point, position, wxyz, fov: float, width: int, height: int) -> tuple[float, float] | None:
    """Pixel (u, v) of a world point, origin top-left; None when the point is behind the camera."""
    p_cam = quat_to_matrix(wxyz).T @ (np.asarray(point, dtype=float) - np.asarray(position, dtype=float))
    if p_cam[2] <= 1e-6:
        return None
    f = (height / 2) / math.tan(fov / 2)
    return width / 2 + f * p_cam[0] / p_cam[2], height / 2 + f * p_cam[1] / p_cam[2]


def project_for_camera(point, camera) -> tuple[float, float] | None:
    """The same with a viser ``CameraHandle`` (``client.camera``)."""
    return project(point, camera.position, camera.wxyz, camera.fov, camera.image_width, camera.image_height)
