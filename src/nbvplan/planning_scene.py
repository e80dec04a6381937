"""The scene the planner plans on: a mesh, the ground model under it, and how to read its canopy.

A photogrammetry mesh of a forest's first, top-down flight is not the forest: it has no ground
under closed crowns, its canopy is a blanket (OpenDroneMap's default mesh is 2.5D: one height
per cell, from its surface model), and the edges of its gaps become walls from the crown tops
down to the ground. Planned on as it is, it hides every ground point under a crown from every
camera above it. This module builds the scene the planner needs from such a mesh:

- **Ground** (a :class:`~nbvplan.ground.GroundModel`, estimated or given): the mesh's faces that
  lie within ``ground_band_m`` of the model are replaced by the model's own triangles, labelled
  :attr:`~nbvplan.scene.FaceLabel.GROUND`, so the fitness can be summed over ground the mesh
  lacks (``roi="ground"``), while the mesh and the ground itself still occlude.
- **Canopy** (a :class:`CanopyModel`, optional): the mesh's steep faces (the walls of gaps) are
  dropped, and the canopy becomes a slab from the surface down to its *underside*, the ground
  plus ``crown_base_fraction`` of the canopy's height, where the canopy stands at least
  ``min_canopy_m`` above the ground. Under the underside is the open space between the trunks
  that oblique views look through, as under the crowns of a real forest.

Frames: the mesh's frame, metres, z up (docs/architecture.md). Pure core: arrays in, a
:class:`~nbvplan.scene.Scene` out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from nbvplan.checks import check_number
from nbvplan.errors import InputError
from nbvplan.ground import GroundModel, heightfield_mesh
from nbvplan.scene import FaceLabel, Scene

DEFAULT_GROUND_BAND_M = 0.3
"""Mesh faces whose corners all lie at most this far above the ground model are the ground
itself (in the mesh's version) and are replaced by the model's triangles."""


@dataclass(frozen=True)
class CanopyModel:
    """How the planner reads a 2.5D canopy; defaults calibrated on the simulator's forests
    (see docs/study.md, "Planning on what the first flight reconstructed")."""

    wall_slope_deg: float = 60.0
    """Faces steeper than this (angle between the face's normal and the vertical) are walls of
    the 2.5D surface, not surfaces a camera sees, and are dropped; in (0, 90]."""
    crown_base_fraction: float = 0.45
    """The canopy's underside stands this fraction of the canopy's height above the ground
    (the simulator's crown bases stand 2.5 to 5 m up under crown tops of 5.5 to 11 m); in
    [0, 1]. 0 closes the space under the canopy (a solid blanket)."""
    min_canopy_m: float = 1.5
    """Where the surface stands less than this above the ground it is ground or low
    vegetation: no slab, no underside; in [0, 100]."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "wall_slope_deg", check_number(
            "wall_slope_deg", self.wall_slope_deg, 0.0, 90.0, low_open=True))
        object.__setattr__(self, "crown_base_fraction", check_number(
            "crown_base_fraction", self.crown_base_fraction, 0.0, 1.0))
        object.__setattr__(self, "min_canopy_m", check_number(
            "min_canopy_m", self.min_canopy_m, 0.0, 100.0))


@dataclass(frozen=True, eq=False)
class PlanningScene:
    """The scene to plan on and what it was made of."""

    scene: Scene
    """Kept mesh faces (their labels, or unknown), then the ground model's triangles
    (ground), then the canopy's underside (foliage)."""
    ground_vertex_ids: np.ndarray | None
    """(K,) int64: the ground model's vertices in ``scene``; None without a ground model."""
    n_dropped_ground: int = 0
    """Mesh faces replaced by the ground model."""
    n_dropped_walls: int = 0
    """Mesh faces dropped as walls."""
    n_underside_faces: int = 0
    """Faces of the canopy's underside."""


def planning_scene(scene: Scene, ground: GroundModel | None = None,
                   canopy: CanopyModel | None = None,
                   ground_band_m: float = DEFAULT_GROUND_BAND_M) -> PlanningScene:
    """The scene to plan on (see the module docstring); ``scene`` itself when both are None.

    Parameters
    ----------
    scene : the mesh as read (true or reconstructed)
    ground : the ground under it, in the same frame; None: the mesh is all there is
    canopy : how to read a 2.5D canopy; needs ``ground``
    ground_band_m : see :data:`DEFAULT_GROUND_BAND_M`; in [0, 10]

    Raises
    ------
    InputError
        A canopy model without a ground model, a bad band, or a ground model that lies nowhere
        under the mesh.
    """
    band = check_number("ground_band_m", ground_band_m, 0.0, 10.0)
    if ground is None:
        if canopy is not None:
            raise InputError("", "canopy", "reading the canopy needs a ground model")
        return PlanningScene(scene, None)
    vertices, faces = scene.vertices_m, scene.faces
    labels = (scene.face_labels if scene.face_labels is not None
              else np.full(len(faces), FaceLabel.UNKNOWN, dtype=np.uint8))
    ground_under = ground.height_at(vertices[:, :2])
    if not np.isfinite(ground_under).any():
        raise InputError("", "ground", "the ground model lies nowhere under the mesh")
    above = vertices[:, 2] - np.where(np.isfinite(ground_under), ground_under, -np.inf)
    on_ground = (above[faces] <= band).all(axis=1)
    keep = ~on_ground
    n_walls = 0
    parts = []
    if canopy is not None:
        walls = keep & _steep(vertices, faces, canopy.wall_slope_deg)
        n_walls = int(walls.sum())
        keep &= ~walls
    parts.append((vertices, faces[keep], labels[keep]))
    ground_vertices, ground_faces = ground.mesh()
    parts.append((ground_vertices, ground_faces,
                  np.full(len(ground_faces), FaceLabel.GROUND, dtype=np.uint8)))
    n_underside = 0
    if canopy is not None:
        under_vertices, under_faces = _underside(scene, ground, canopy)
        n_underside = len(under_faces)
        parts.append((under_vertices, under_faces,
                      np.full(len(under_faces), FaceLabel.FOLIAGE, dtype=np.uint8)))
    combined_vertices, combined_faces, combined_labels, ground_ids = _combine(parts, ground_part=1)
    combined = Scene.from_arrays(combined_vertices, combined_faces, combined_labels)
    return PlanningScene(combined, ground_ids, int(on_ground.sum()), n_walls, n_underside)


def canopy_top_m(scene: Scene, ground: GroundModel) -> np.ndarray:
    """(ny, nx) float64, metres: the height of the mesh's top surface at each ground sample
    (the first hit of a downward ray from above the mesh), NaN where none is hit or the ground
    is unknown."""
    xy = ground.sample_xy().reshape(-1, 2)
    top = scene.bounds_m[1, 2] + 1.0
    origins = np.column_stack([xy, np.full(len(xy), top)])
    down = np.broadcast_to(np.array([0.0, 0.0, -1.0]), origins.shape)
    face, distance = scene.cast_rays(origins, down)
    heights = np.where(face >= 0, top - distance, np.nan)
    heights[~ground.known.ravel()] = np.nan
    return heights.reshape(ground.shape)


def canopy_volume_m(scene: Scene, ground: GroundModel, canopy: CanopyModel
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(underside, top): two (ny, nx) float64 grids on ``ground``'s samples, metres, mesh
    frame: the canopy's volume as the slab reads it, from the ground plus
    ``crown_base_fraction`` of the canopy's height up to the mesh's top surface
    (:func:`canopy_top_m`); both NaN where the surface stands less than ``min_canopy_m`` above
    the ground, or either is unknown. The slab's underside and the porous canopy's volume
    (:mod:`nbvplan.porous_canopy`) are this one reading."""
    top = canopy_top_m(scene, ground)
    height = top - ground.heights_m
    with np.errstate(invalid="ignore"):
        canopy_cells = np.isfinite(height) & (height >= canopy.min_canopy_m)
    underside = np.where(canopy_cells, ground.heights_m + canopy.crown_base_fraction * height,
                         np.nan)
    return underside, np.where(canopy_cells, top, np.nan)


def _underside(scene: Scene, ground: GroundModel, canopy: CanopyModel
               ) -> tuple[np.ndarray, np.ndarray]:
    """The canopy's underside as a height grid mesh: ground + fraction x canopy height where
    the canopy stands high enough (normals down: it is seen from below)."""
    if canopy.crown_base_fraction == 0.0:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    underside, _ = canopy_volume_m(scene, ground, canopy)
    if not np.isfinite(underside).any():
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    vertices, faces = heightfield_mesh(ground.origin_m, ground.cell_m, underside)
    return vertices, faces[:, ::-1].copy()


def _steep(vertices: np.ndarray, faces: np.ndarray, limit_deg: float) -> np.ndarray:
    """(F,) bool: faces whose normal is more than ``limit_deg`` from the vertical."""
    corners = vertices[faces]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    length = np.linalg.norm(normals, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        vertical = np.abs(normals[:, 2]) / length
    return np.nan_to_num(vertical, nan=1.0) < math.cos(math.radians(limit_deg))


def _combine(parts, ground_part: int):
    """Concatenate (vertices, faces, labels) parts, dropping vertices no face uses; returns the
    combined arrays and the ids of part ``ground_part``'s vertices in them."""
    vertices, faces, labels, owner = [], [], [], []
    offset = 0
    for index, (v, f, lab) in enumerate(parts):
        vertices.append(np.asarray(v, dtype=np.float64))
        faces.append(np.asarray(f, dtype=np.int64).reshape(-1, 3) + offset)
        labels.append(np.asarray(lab, dtype=np.uint8))
        owner.append(np.full(len(v), index))
        offset += len(v)
    all_vertices, all_faces = np.concatenate(vertices), np.concatenate(faces)
    used = np.zeros(len(all_vertices), dtype=bool)
    used[all_faces.ravel()] = True
    new_index = np.cumsum(used) - 1
    owner_all = np.concatenate(owner)[used]
    return (all_vertices[used], new_index[all_faces], np.concatenate(labels),
            np.flatnonzero(owner_all == ground_part))
