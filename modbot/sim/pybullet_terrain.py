"""Put a terrain into a PyBullet world: an infinite ground plane plus the terrain's boxes.

The boxes go into static bodies with compound collision shapes of up to 16 boxes each, so a terrain costs a
few calls rather than two per box: about a millisecond for stairs. Static boxes step about as fast as flat
ground, where a heightfield of the same detail is 2-3 times slower (``modbot bench sim``).
"""

from __future__ import annotations

import numpy as np
import pybullet as p

from modbot.terrain.geometry import Terrain

GROUND_RGBA = (0.55, 0.55, 0.5, 1.0)
BOX_RGBA = (0.75, 0.6, 0.4, 1.0)
# PyBullet keeps at most 16 shapes of a create*ShapeArray call (MAX_COMPOUND_COLLISION_SHAPES): it silently drops
# further collision shapes and crashes on further visual ones.
SHAPES_PER_BODY = 16
GROUND_VISUAL_THICKNESS = 0.01  # m; the ground's visual is a slab over the terrain's extent, its top at z=0


def build_terrain(client: int, terrain: Terrain, friction: float = 0.8) -> list[int]:
    """Create the terrain in ``client``; returns the body ids (the plane first, then the bodies holding the boxes)."""
    x_min, x_max, y_min, y_max = terrain.extent
    plane_shape = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client)
    # An explicit visual: without one PyBullet spends ~20 ms failing to make a default visual for a plane.
    plane_visual = p.createVisualShape(
        p.GEOM_BOX, halfExtents=[(x_max - x_min) / 2, (y_max - y_min) / 2, GROUND_VISUAL_THICKNESS / 2],
        visualFramePosition=[(x_max + x_min) / 2, (y_max + y_min) / 2, -GROUND_VISUAL_THICKNESS / 2],
        rgbaColor=GROUND_RGBA, physicsClientId=client)
    bodies = [p.createMultiBody(0, plane_shape, plane_visual, physicsClientId=client)]
    for start in range(0, len(terrain.boxes), SHAPES_PER_BODY):
        bodies.append(_box_body(client, terrain.boxes[start:start + SHAPES_PER_BODY]))
    for body in bodies:
        p.changeDynamics(body, -1, lateralFriction=friction, physicsClientId=client)
    return bodies


def _box_body(client: int, boxes: np.ndarray) -> int:
    """One static body whose compound collision and visual shapes are ``boxes``."""
    n = len(boxes)
    half = ((boxes[:, 1::2] - boxes[:, 0::2]) / 2).tolist()
    centre = ((boxes[:, 1::2] + boxes[:, 0::2]) / 2).tolist()
    shape = p.createCollisionShapeArray([p.GEOM_BOX] * n, halfExtents=half, collisionFramePositions=centre,
                                        physicsClientId=client)
    visual = p.createVisualShapeArray([p.GEOM_BOX] * n, halfExtents=half, visualFramePositions=centre,
                                      rgbaColors=[BOX_RGBA] * n, physicsClientId=client)
    return p.createMultiBody(0, shape, visual, physicsClientId=client)
