"""Terrains as data: specs (``terrains/*.json``), box geometry, the heightmap observation (numpy) and meshes.

No physics engine and no torch here: the PyBullet world builder is ``modbot.sim.pybullet_terrain`` and the
differentiable torch sampler ``modbot.learn.height_grid``.
"""

from modbot.terrain.geometry import GRID_RESOLUTION, MAX_HEIGHT_CM, HeightGrid, Terrain, make_terrain
from modbot.terrain.heightmap import (
    HEIGHTMAP_EXTENT,
    HEIGHTMAP_POINTS,
    HEIGHTMAP_SPACING,
    heightmap_offsets,
    sample_heightmap,
)
from modbot.terrain.mesh import terrain_mesh
from modbot.terrain.spec import (
    TerrainError,
    TerrainSpec,
    available_terrains,
    load_terrain_spec,
    parse_terrain_spec,
)

__all__ = [
    "GRID_RESOLUTION",
    "HEIGHTMAP_EXTENT",
    "HEIGHTMAP_POINTS",
    "HEIGHTMAP_SPACING",
    "MAX_HEIGHT_CM",
    "HeightGrid",
    "Terrain",
    "TerrainError",
    "TerrainSpec",
    "available_terrains",
    "heightmap_offsets",
    "load_terrain_spec",
    "make_terrain",
    "parse_terrain_spec",
    "sample_heightmap",
    "terrain_mesh",
]
