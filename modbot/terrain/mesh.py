"""A triangle mesh of a terrain for viewers: the ground quad over the terrain's extent plus every box."""

from __future__ import annotations

import numpy as np
import trimesh

from modbot.terrain.geometry import Terrain

# A unit cube centred on the origin; each box is this cube scaled and moved, all boxes at once.
_CUBE = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
_CUBE_VERTICES = np.asarray(_CUBE.vertices, dtype=np.float64)
_CUBE_FACES = np.asarray(_CUBE.faces, dtype=np.int64)


def terrain_mesh(terrain: Terrain) -> tuple[np.ndarray, np.ndarray]:
    """(vertices float32 (V, 3), faces int32 (F, 3)), counter-clockwise seen from outside (normals outward)."""
    x_min, x_max, y_min, y_max = terrain.extent
    ground_v = np.array([[x_min, y_min, 0.0], [x_max, y_min, 0.0], [x_max, y_max, 0.0], [x_min, y_max, 0.0]])
    ground_f = np.array([[0, 1, 2], [0, 2, 3]])
    boxes = terrain.boxes
    lo, hi = boxes[:, 0::2], boxes[:, 1::2]
    box_v = ((lo + hi) / 2)[:, None, :] + (hi - lo)[:, None, :] * _CUBE_VERTICES[None]
    offsets = len(ground_v) + len(_CUBE_VERTICES) * np.arange(len(boxes))
    box_f = _CUBE_FACES[None] + offsets[:, None, None]
    vertices = np.concatenate([ground_v, box_v.reshape(-1, 3)]).astype(np.float32)
    faces = np.concatenate([ground_f, box_f.reshape(-1, 3)]).astype(np.int32)
    return vertices, faces
