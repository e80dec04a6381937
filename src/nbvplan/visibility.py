"""Exact visibility of mesh vertices from cameras: frustum cull, then segment occlusion queries.

Vertex i is visible from camera C when it projects inside C's image (in front of the camera)
and the segment from C's centre to the vertex, shortened by a small relative epsilon so that the
vertex's own faces do not count, crosses no face of the mesh.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from threadpoolctl import threadpool_limits

from nbvplan.camera import Camera, image_mask
from nbvplan.scene import DEFAULT_SEGMENT_EPSILON, Scene


def default_thread_count() -> int:
    """Threads for batch evaluation: every core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not every platform has affinity masks
        return max(1, os.cpu_count() or 1)


class VertexVisibility:
    """Visibility of a fixed set of mesh vertices, for one camera or a batch of cameras.

    Parameters
    ----------
    scene : the mesh and its ray engine (the occluders are all of its faces)
    vertex_ids : (K,) int, optional
        The vertices to test (a region of interest); all vertices when None. Results index
        into this subset.
    epsilon : relative shortening of each camera-to-vertex segment
    n_threads : threads over the cameras of a batch (Embree releases the GIL); None = all cores
    """

    def __init__(self, scene: Scene, vertex_ids: np.ndarray | None = None,
                 epsilon: float = DEFAULT_SEGMENT_EPSILON, n_threads: int | None = None):
        self.scene = scene
        if vertex_ids is None:
            vertex_ids = np.arange(scene.n_vertices)
        self.vertex_ids = np.asarray(vertex_ids, dtype=np.int64)
        self.points_w = np.ascontiguousarray(scene.vertices_m[self.vertex_ids])
        """(K, 3) float64, metres, mesh frame: the vertices under test."""
        self.epsilon = epsilon
        self.n_threads = default_thread_count() if n_threads is None else max(1, int(n_threads))

    @property
    def n_points(self) -> int:
        return len(self.vertex_ids)

    def in_frustum(self, camera: Camera) -> np.ndarray:
        """(M,) int64 indices (into the subset) of the vertices inside the camera's image."""
        points_c = (self.points_w - camera.center_w) @ camera.rotation_cam_from_world.T
        depth = points_c[:, 2]
        k = camera.intrinsics
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / depth
            pixels = np.column_stack([k.focal_px * points_c[:, 0] * inv + k.cx_px,
                                      k.focal_px * points_c[:, 1] * inv + k.cy_px])
        return np.flatnonzero(image_mask(pixels, depth, k))

    def visible(self, camera: Camera) -> np.ndarray:
        """(V,) int64 sorted indices (into the subset) of the vertices the camera sees."""
        candidates = self.in_frustum(camera)
        occluded = self.scene.segments_occluded(camera.center_w, self.points_w[candidates],
                                                self.epsilon)
        return candidates[~occluded]

    def visible_batch(self, cameras: Sequence[Camera]) -> list[np.ndarray]:
        """:meth:`visible` for each camera, threads over cameras; same order as ``cameras``."""
        cameras = list(cameras)
        # numpy's OpenBLAS otherwise spins extra threads on the small matmuls and halves scaling.
        with threadpool_limits(limits=1, user_api="blas"):
            if self.n_threads == 1 or len(cameras) < 2:
                return [self.visible(camera) for camera in cameras]
            with ThreadPoolExecutor(max_workers=min(self.n_threads, len(cameras))) as pool:
                return list(pool.map(self.visible, cameras))

    def view_counts(self, cameras: Sequence[Camera]) -> np.ndarray:
        """(K,) int64: how many of ``cameras`` see each vertex of the subset."""
        counts = np.zeros(self.n_points, dtype=np.int64)
        for seen in self.visible_batch(cameras):
            counts[seen] += 1
        return counts
