"""Exact visibility of mesh vertices from cameras: frustum cull, then segment occlusion queries.

Vertex i is visible from camera C when it projects inside C's image (in front of the camera)
and the segment from C's centre to the vertex, shortened by a small relative epsilon so that the
vertex's own faces do not count, crosses no face of the mesh.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

import numpy as np
from threadpoolctl import threadpool_limits

from nbvplan.camera import Camera
from nbvplan.scene import DEFAULT_SEGMENT_EPSILON, Scene

T = TypeVar("T")


MIN_DEPTH_M = 1e-3
"""Vertices nearer than this along the viewing direction are outside the image."""

CELL_SIZE_M = 2.0
"""Edge of the cubic cells that the frustum cull rejects wholesale."""


def single_threaded_blas():
    """Context: numpy's BLAS on one thread.

    OpenBLAS otherwise wakes extra threads for the many small (N, 3) x (3, 3) products of the
    hot path; on 2 cores that made J_d 8x slower and halved the thread scaling of a batch.
    """
    return threadpool_limits(limits=1, user_api="blas")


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
        cells = _CellIndex(self.points_w)
        self._cells = cells
        # The vertices in cell order, so a frustum's surviving cells are runs of rows.
        self._sorted_points_w = np.ascontiguousarray(self.points_w[cells.order])

    @property
    def n_points(self) -> int:
        return len(self.vertex_ids)

    def _frustum_rows(self, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
        """Rows (of the cell-ordered arrays) of the vertices inside the camera's image, and
        their offsets from the camera centre, (M, 3) float64 metres.

        Cells wholly inside the frustum are taken whole, cells wholly outside skipped; only the
        vertices of cells that straddle a plane are tested one by one.
        """
        normals = _frustum_normals(camera)
        inside_rows, boundary_rows = self._cells.classify(camera.center_w, normals)
        offsets = self._sorted_points_w[boundary_rows] - camera.center_w
        side = offsets @ normals.T  # (M, 5)
        inside = ((side[:, 0] > MIN_DEPTH_M) & (side[:, 1] >= 0.0) & (side[:, 2] >= 0.0)
                  & (side[:, 3] > 0.0) & (side[:, 4] > 0.0))
        rows = np.concatenate([inside_rows, boundary_rows[inside]])
        return rows, np.concatenate([self._sorted_points_w[inside_rows] - camera.center_w,
                                     offsets[inside]])

    def in_frustum(self, camera: Camera) -> np.ndarray:
        """(M,) int64 sorted indices (into the subset) of the vertices inside the camera's image.

        Whole cells of vertices outside one of the frustum's planes are skipped first; the
        survivors get the same test as :func:`nbvplan.camera.image_mask`, written without a
        division: 0 <= f x + cx z < W z and 0 <= f y + cy z < H z, with z > MIN_DEPTH_M.
        """
        return np.sort(self._cells.order[self._frustum_rows(camera)[0]])

    def visible(self, camera: Camera) -> np.ndarray:
        """(V,) int64 sorted indices (into the subset) of the vertices the camera sees."""
        rows, offsets = self._frustum_rows(camera)
        if len(rows) == 0:
            return rows
        origin = self.scene.to_engine_frame(camera.center_w)
        # The segment's direction is its float64 offset, rounded once to the engine's float32.
        occluded = self.scene.engine_segments_occluded(origin, offsets.astype(np.float32),
                                                       self.epsilon)
        return np.sort(self._cells.order[rows[~occluded]])

    def visible_batch(self, cameras: Sequence[Camera]) -> list[np.ndarray]:
        """:meth:`visible` for each camera, threads over cameras; same order as ``cameras``."""
        return self.map_visible(cameras, lambda camera, visible: visible)

    def map_visible(self, cameras: Sequence[Camera],
                    function: Callable[[Camera, np.ndarray], T]) -> list[T]:
        """``function(camera, visible(camera))`` for each camera, on the batch's threads.

        Scoring inside the worker threads parallelises the fitness as well as the ray queries;
        ``function`` must only read shared state.
        """
        cameras = list(cameras)

        def work(camera: Camera) -> T:
            return function(camera, self.visible(camera))

        with single_threaded_blas():
            if self.n_threads == 1 or len(cameras) < 2:
                return [work(camera) for camera in cameras]
            with ThreadPoolExecutor(max_workers=min(self.n_threads, len(cameras))) as pool:
                return list(pool.map(work, cameras))

    def view_counts(self, cameras: Sequence[Camera]) -> np.ndarray:
        """(K,) int64: how many of ``cameras`` see each vertex of the subset."""
        counts = np.zeros(self.n_points, dtype=np.int64)
        for seen in self.visible_batch(cameras):
            counts[seen] += 1
        return counts


def _frustum_normals(camera: Camera) -> np.ndarray:
    """(5, 3) world-frame normals of the image frustum, facing inwards.

    Row 0 is the viewing direction (the near plane); rows 1-4 bound u >= 0, v >= 0, u < W and
    v < H: a point p is inside when (p - centre) . n >= 0 (> 0 for the far sides and the near
    plane's MIN_DEPTH_M).
    """
    right, down, forward = camera.rotation_cam_from_world
    k = camera.intrinsics
    return np.stack([forward,
                     k.focal_px * right + k.cx_px * forward,
                     k.focal_px * down + k.cy_px * forward,
                     -k.focal_px * right + (k.width_px - k.cx_px) * forward,
                     -k.focal_px * down + (k.height_px - k.cy_px) * forward])


class _CellIndex:
    """Vertices bucketed into cubic cells, so a frustum cull can treat whole cells at once.

    ``order`` lists the vertex indices cell by cell; cell c owns rows ``start[c]:stop[c]`` of
    it. Each cell is bounded by a sphere (``centres``, ``radii``) around its vertices.
    """

    def __init__(self, points_w: np.ndarray, cell_m: float = CELL_SIZE_M):
        if len(points_w) == 0:
            self.order = np.zeros(0, dtype=np.int64)
            self.start = self.stop = np.zeros(0, dtype=np.int64)
            self.centres, self.radii = np.zeros((0, 3)), np.zeros(0)
            return
        keys = np.floor((points_w - points_w.min(axis=0)) / cell_m).astype(np.int64)
        _, cell_of_point = np.unique(keys, axis=0, return_inverse=True)
        cell_of_point = cell_of_point.ravel()
        self.order = np.argsort(cell_of_point, kind="stable")
        counts = np.bincount(cell_of_point)
        self.stop = np.cumsum(counts)
        self.start = self.stop - counts
        lower = np.full((len(counts), 3), np.inf)
        upper = np.full((len(counts), 3), -np.inf)
        np.minimum.at(lower, cell_of_point, points_w)
        np.maximum.at(upper, cell_of_point, points_w)
        self.centres = (lower + upper) / 2.0
        # Half the box diagonal, padded so that rounding never puts a vertex outside.
        self.radii = np.linalg.norm(upper - lower, axis=1) / 2.0 * (1 + 1e-9) + 1e-9

    def classify(self, centre_w: np.ndarray, normals: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Rows of the cells wholly inside the frustum, and rows of the cells that straddle it.

        ``normals`` are the (5, 3) inward plane normals of :func:`_frustum_normals`; the
        near plane (row 0) sits ``MIN_DEPTH_M`` in front of the centre.
        """
        if len(self.start) == 0:
            return self.order[:0], self.order[:0]
        lengths = np.linalg.norm(normals, axis=1)
        distance = (self.centres - centre_w) @ (normals / lengths[:, None]).T  # (C, 5)
        distance[:, 0] -= MIN_DEPTH_M
        margin = distance / self.radii[:, None]
        outside = np.any(margin < -1.0, axis=1)
        inside = np.all(margin > 1.0, axis=1)
        return (self._rows(np.flatnonzero(inside)),
                self._rows(np.flatnonzero(~inside & ~outside)))

    def _rows(self, cells: np.ndarray) -> np.ndarray:
        """Concatenated ``start[c]:stop[c]`` of the given cells, as one cumulative sum."""
        if len(cells) == 0:
            return self.order[:0]
        lengths = self.stop[cells] - self.start[cells]
        steps = np.ones(int(lengths.sum()), dtype=np.int64)
        steps[0] = self.start[cells[0]]
        steps[np.cumsum(lengths)[:-1]] = self.start[cells[1:]] - self.stop[cells[:-1]] + 1
        return np.cumsum(steps)
