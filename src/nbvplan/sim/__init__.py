"""Simulation: random forests with hidden targets, a ray-cast renderer and target detection.

The function ``render`` is not re-exported here: the name would shadow the
``nbvplan.sim.render`` module; import it from there.
"""

from nbvplan.sim.forest import (
    BENCHMARK_CONFIG,
    DEFAULT_NADIR_ALTITUDE_M,
    CrownShape,
    Forest,
    ForestConfig,
    Posture,
    Target,
    Terrain,
    Tree,
    default_intrinsics,
    generate_forest,
    initial_nadir_cameras,
)
from nbvplan.sim.render import Render, detect_targets, detect_targets_full_render

__all__ = [
    "BENCHMARK_CONFIG",
    "DEFAULT_NADIR_ALTITUDE_M",
    "CrownShape",
    "Forest",
    "ForestConfig",
    "Posture",
    "Render",
    "Target",
    "Terrain",
    "Tree",
    "default_intrinsics",
    "detect_targets",
    "detect_targets_full_render",
    "generate_forest",
    "initial_nadir_cameras",
]
