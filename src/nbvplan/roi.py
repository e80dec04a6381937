"""The region of interest: which of the mesh's vertices a plan's fitness is summed over.

:func:`roi_vertex_ids`: every vertex or the ground (labelled, else found by height), cut to a
search area polygon in the mesh frame where there is one. The whole mesh still occludes; only
the sum is cut.
"""

from __future__ import annotations

import numpy as np

from nbvplan.checks import check_choice
from nbvplan.errors import InputError
from nbvplan.scene import FaceLabel, Scene

ROI_KINDS = ("all", "ground")

GROUND_BAND_M = 0.5
"""On a mesh without labels, 'ground' is every vertex within this height above the lowest
surface (the lowest vertex in its 1 m x 1 m column of the mesh's footprint)."""


def roi_vertex_ids(scene: Scene, roi: str = "all", search_area=None) -> np.ndarray:
    """(K,) int64 vertices the fitness is summed over, ascending.

    ``all``: every vertex. ``ground``: vertices labelled ground when the mesh has labels, else
    those within ``GROUND_BAND_M`` of the lowest surface (see there).

    ``search_area``: a shapely Polygon or MultiPolygon in the mesh frame's (x, y), metres, or
    None (the whole mesh): only the vertices of the region whose (x, y) lies inside it or on
    its edge count, whatever their height. Raises InputError (``search_area``) when none does.
    """
    ids = _roi_ids(scene, roi)
    if search_area is None:
        return ids
    import shapely

    points = scene.vertices_m[ids]
    # On the edge counts as inside: a box drawn along the mesh's grid lines keeps its edges.
    ids = ids[shapely.intersects_xy(search_area, points[:, 0], points[:, 1])]
    if len(ids) == 0:
        (mx0, my0, _), (mx1, my1, _) = scene.bounds_m
        ax0, ay0, ax1, ay1 = search_area.bounds
        region = "of the mesh's vertices" if roi == "all" else "of the mesh's ground"
        raise InputError("", "search_area", f"holds none {region} (the area spans x "
                         f"{ax0:.1f}..{ax1:.1f} m, y {ay0:.1f}..{ay1:.1f} m; the mesh x "
                         f"{mx0:.1f}..{mx1:.1f} m, y {my0:.1f}..{my1:.1f} m, in the mesh frame)")
    return ids


def _roi_ids(scene: Scene, roi: str) -> np.ndarray:
    if roi == "all":
        return np.arange(scene.n_vertices)
    check_choice("roi", roi, ROI_KINDS)
    labels = scene.vertex_labels()
    if labels is not None and np.any(labels == FaceLabel.GROUND):
        return np.flatnonzero(labels == FaceLabel.GROUND)
    points = scene.vertices_m
    cell = np.floor((points[:, :2] - points[:, :2].min(axis=0)) / 1.0).astype(np.int64)
    key = cell[:, 0] * (cell[:, 1].max() + 1) + cell[:, 1]
    _, inverse = np.unique(key, return_inverse=True)
    lowest = np.full(inverse.max() + 1, np.inf)
    np.minimum.at(lowest, inverse, points[:, 2])
    return np.flatnonzero(points[:, 2] <= lowest[inverse] + GROUND_BAND_M)



__all__ = ["GROUND_BAND_M", "ROI_KINDS", "roi_vertex_ids"]
