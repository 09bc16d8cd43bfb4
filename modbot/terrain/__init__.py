"""Terrains: specs (``terrains/*.json``), box geometry, heightmap observations, PyBullet worlds and meshes."""

from modbot.terrain.geometry import GRID_RESOLUTION, MAX_HEIGHT_CM, HeightGrid, Terrain, make_terrain
from modbot.terrain.heightmap import (
    HEIGHTMAP_EXTENT,
    HEIGHTMAP_POINTS,
    HEIGHTMAP_SPACING,
    TorchHeightGrid,
    heightmap_offsets,
    sample_heightmap,
)
from modbot.terrain.mesh import terrain_mesh
from modbot.terrain.pybullet_terrain import build_terrain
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
    "TorchHeightGrid",
    "available_terrains",
    "build_terrain",
    "heightmap_offsets",
    "load_terrain_spec",
    "make_terrain",
    "parse_terrain_spec",
    "sample_heightmap",
    "terrain_mesh",
]
