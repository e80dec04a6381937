"""Exact visibility of mesh vertices from cameras: frustum cull, then segment occlusion queries.

Vertex i is visible from camera C when it projects inside C's image (in front of the camera)
and the segment from C's centre to the vertex, shortened by a small relative epsilon so that the
vertex's own faces do not count, crosses no face of the mesh.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

import numpy as np
from threadpoolctl import threadpool_limits

from nbvplan.camera import Camera
from nbvplan.errors import InputError
from nbvplan.scene import DEFAULT_SEGMENT_EPSILON, Scene

T = TypeVar("T")


MIN_DEPTH_M = 1e-3
"""Vertices nearer than this along the viewing direction are outside the image."""

CELL_SIZE_M = 2.0
"""Edge of the cubic cells that the frustum cull rejects wholesale."""

DEFAULT_SKY_GRID = 24
"""Sky table resolution: G x G octahedral direction bins over the upper hemisphere (about
6 degrees across a bin at G = 24). On the 6 forests of benchmarks/plan_quality.py, G = 24
planned as well as G = 32 (99.8 % against 99.9 % of the exact search's J_d) for 56 % of
the rays."""

SKY_RAY_START_M = 3e-3
"""Sky rays start this far from their vertex, clear of the vertex's own faces (the exact
segments end about as far short of theirs: 1e-4 of a 30 m segment)."""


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
        self._sorted_vertex_ids = self.vertex_ids[cells.order]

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

    @property
    def cells(self) -> _CellIndex:
        """The cell index: ``start``, ``stop`` (rows of each cell in the cell-ordered arrays),
        ``centres`` and ``radii`` (bounding spheres), for kernels that cull cells themselves."""
        return self._cells

    @property
    def sorted_points_w(self) -> np.ndarray:
        """(K, 3) float64: the vertices under test in cell order."""
        return self._sorted_points_w

    @property
    def sorted_subset_index(self) -> np.ndarray:
        """(K,) int64: cell-ordered row -> index into the subset."""
        return self._cells.order

    @property
    def sorted_vertex_ids(self) -> np.ndarray:
        """(K,) int64: cell-ordered row -> mesh vertex id."""
        return self._sorted_vertex_ids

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

    def estimated_visible(self, camera: Camera, sky: SkyTable) -> tuple[np.ndarray, np.ndarray]:
        """Visibility from the sky table instead of ray queries (cameras above all geometry).

        Returns
        -------
        indices : (V,) int64 subset indices of the vertices with a non-zero estimate
        weights : (V,) float64 in (0, 1]: the estimated probability that each is visible
        """
        rows, offsets = self._frustum_rows(camera)
        weights = sky.clear_fraction(self._sorted_vertex_ids[rows], -offsets)
        keep = weights > 0.0
        return self._cells.order[rows[keep]], weights[keep]

    def visible_batch(self, cameras: Sequence[Camera]) -> list[np.ndarray]:
        """:meth:`visible` for each camera, threads over cameras; same order as ``cameras``."""
        return self.map_threads(cameras, self.visible)

    def map_visible(self, cameras: Sequence[Camera],
                    function: Callable[[Camera, np.ndarray], T]) -> list[T]:
        """``function(camera, visible(camera))`` for each camera, on the batch's threads.

        Scoring inside the worker threads parallelises the fitness as well as the ray queries;
        ``function`` must only read shared state.
        """
        return self.map_threads(cameras, lambda camera: function(camera, self.visible(camera)))

    def map_threads(self, items: Sequence, work: Callable[[object], T]) -> list[T]:
        """``work(item)`` for each item (cameras, chunks of poses) on this object's threads,
        BLAS on one thread; results in the order of ``items``."""
        items = list(items)
        with single_threaded_blas():
            if self.n_threads == 1 or len(items) < 2:
                return [work(item) for item in items]
            with ThreadPoolExecutor(max_workers=min(self.n_threads, len(items))) as pool:
                return list(pool.map(work, items))

    def sky_table(self, grid: int = DEFAULT_SKY_GRID) -> SkyTable:
        """The scene's sky table with rows for at least these vertices (built on demand, kept
        on the scene so that later plans on the same scene reuse it)."""
        key = ("sky_table", grid)
        table = self.scene.cache.get(key)
        if table is None:
            table = self.scene.cache[key] = SkyTable(self.scene, grid)
        table.ensure(self.vertex_ids, self.n_threads)
        return table

    def view_counts(self, cameras: Sequence[Camera]) -> np.ndarray:
        """(K,) int64: how many of ``cameras`` see each vertex of the subset."""
        counts = np.zeros(self.n_points, dtype=np.int64)
        for seen in self.visible_batch(cameras):
            counts[seen] += 1
        return counts


def _frustum_normals(camera: Camera) -> np.ndarray:
    """(5, 3) world-frame normals of the camera's image frustum, facing inwards (see
    :func:`frustum_normals`)."""
    return frustum_normals(camera.rotation_cam_from_world, camera.intrinsics)


def frustum_normals(rotations_cam_from_world: np.ndarray, intrinsics) -> np.ndarray:
    """(..., 5, 3) world-frame normals of image frustums, facing inwards.

    Parameters
    ----------
    rotations_cam_from_world : (..., 3, 3) float64, rows = right, down, forward in the world
    intrinsics : the :class:`~nbvplan.camera.Intrinsics` shared by the cameras

    Row 0 is the viewing direction (the near plane); rows 1-4 bound u >= 0, v >= 0, u < W and
    v < H: a point p is inside when (p - centre) . n >= 0 (> 0 for the far sides and the near
    plane's MIN_DEPTH_M).
    """
    rotations = np.asarray(rotations_cam_from_world, dtype=np.float64)
    right, down, forward = rotations[..., 0, :], rotations[..., 1, :], rotations[..., 2, :]
    k = intrinsics
    return np.stack([forward,
                     k.focal_px * right + k.cx_px * forward,
                     k.focal_px * down + k.cy_px * forward,
                     -k.focal_px * right + (k.width_px - k.cx_px) * forward,
                     -k.focal_px * down + (k.height_px - k.cy_px) * forward], axis=-2)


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


class SkyTable:
    """Whether the ray from each vertex towards each direction bin of the sky is clear.

    For a camera above every face of the mesh, the segment from a vertex up to the camera is
    clear exactly when the whole ray from the vertex in that direction is: beyond the camera
    there is nothing left to hit. So one table per scene, G x G rays per vertex, answers every
    such camera by a lookup. Directions map to the square by the octahedral map of the upper
    hemisphere; a lookup interpolates bilinearly between the 4 nearest bin centres, so it
    returns the estimated probability that the vertex is visible, not a yes/no.

    Rows are cast on demand by :meth:`ensure`, for the vertices a search asks about only, and
    stored compactly: a 2-million-vertex mesh whose search looks at 16,384 of them holds 16,384
    rows of 72 bytes (1.2 MB at G = 24), not 2 million.
    """

    def __init__(self, scene: Scene, grid: int = DEFAULT_SKY_GRID):
        if isinstance(grid, bool) or not isinstance(grid, int) or not 2 <= grid <= 256:
            raise InputError("", "sky_grid", f"must be an integer in 2..256, got {grid!r}")
        self.scene = scene
        self.grid = grid
        self.row_of_vertex = np.full(scene.n_vertices, -1, dtype=np.int64)
        """(N,) int64: the table row of each mesh vertex, -1 where not cast yet."""
        self.row_bytes = (grid * grid + 7) // 8
        """Bytes per row: one bit per bin, bin (i, j) is bit ``i * G + j`` (little-endian)."""
        self.packed = np.zeros((0, self.row_bytes), dtype=np.uint8)
        """(R, row_bytes) uint8: the rows, 8 bins a byte, so a lookup touches one cache line
        and 16 384 rows fit in 1.2 MB at G = 24."""
        self._lock = threading.Lock()

    @property
    def n_rows(self) -> int:
        """How many vertices have been cast."""
        return len(self.packed)

    @property
    def clear(self) -> np.ndarray:
        """(R, G, G) bool: True where the ray from row r's vertex to bin (i, j)'s centre is
        clear (unpacked; for inspection and the numpy reference path)."""
        g = self.grid
        bits = np.unpackbits(self.packed, axis=1, count=g * g, bitorder="little")
        return bits.reshape(-1, g, g).astype(bool)

    @staticmethod
    def bin_directions(grid: int) -> np.ndarray:
        """(G, G, 3) unit directions of the bin centres (upper hemisphere, z >= 0)."""
        centres = (np.arange(grid) + 0.5) / grid
        u, v = np.meshgrid(centres, centres, indexing="ij")
        px, py = u + v - 1.0, u - v
        pz = 1.0 - np.abs(px) - np.abs(py)
        d = np.stack([px, py, pz], axis=-1)
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def ensure(self, vertex_ids: np.ndarray, n_threads: int | None = None,
               chunk: int = 256) -> None:
        """Cast the G x G rays of every listed vertex not cast yet (threads over chunks)."""
        with self._lock:
            todo = np.unique(np.asarray(vertex_ids, dtype=np.int64))
            todo = todo[self.row_of_vertex[todo] < 0]
            if len(todo) == 0:
                return
            directions = self.bin_directions(self.grid).reshape(-1, 3)
            n_bins = len(directions)
            # In the engine's float32 frame from the start: numpy work here holds the GIL, so
            # the less of it, the better the threads scale.
            tiled = np.tile(directions.astype(np.float32), (chunk, 1))
            lift = (SKY_RAY_START_M * directions).astype(np.float32)
            points_e = self.scene.to_engine_frame(self.scene.vertices_m[todo])
            first = self.n_rows
            fresh = np.zeros((len(todo), self.row_bytes), dtype=np.uint8)

            def work(start: int) -> None:
                stop = min(start + chunk, len(todo))
                origins = (points_e[start:stop, None, :] + lift[None]).reshape(-1, 3)
                blocked = self.scene.engine_rays_blocked(origins,
                                                         tiled[:(stop - start) * n_bins])
                fresh[start:stop] = np.packbits(~blocked.reshape(stop - start, n_bins), axis=1,
                                                bitorder="little")

            threads = default_thread_count() if n_threads is None else max(1, n_threads)
            with single_threaded_blas(), ThreadPoolExecutor(max_workers=threads) as pool:
                list(pool.map(work, range(0, len(todo), chunk)))
            self.packed = np.concatenate([self.packed, fresh])
            self.row_of_vertex[todo] = np.arange(first, first + len(todo))

    def rows(self, vertex_ids: np.ndarray) -> np.ndarray:
        """(M,) int64 table rows of mesh vertices that have been cast."""
        rows = self.row_of_vertex[np.asarray(vertex_ids, dtype=np.int64)]
        if len(rows) and rows.min() < 0:
            raise ValueError("sky table: a vertex was looked up before it was cast")
        return rows

    def clear_fraction(self, vertex_ids: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """Bilinear estimate in [0, 1] that each vertex sees along its direction.

        Parameters
        ----------
        vertex_ids : (M,) mesh vertex ids, already cast
        directions : (M, 3) vectors from the vertex towards the camera, z > 0 (any length)
        """
        if len(vertex_ids) == 0:
            return np.zeros(0)
        rows = self.rows(vertex_ids)
        g = self.grid
        l1 = np.abs(directions).sum(axis=1)
        px, py = directions[:, 0] / l1, directions[:, 1] / l1
        # Continuous bin coordinates; bin centres sit at integers + 0.5.
        x = np.clip((px + py + 1.0) * (0.5 * g) - 0.5, 0.0, g - 1.0)
        y = np.clip((px - py + 1.0) * (0.5 * g) - 0.5, 0.0, g - 1.0)
        i0 = np.minimum(x.astype(np.int64), g - 2)
        j0 = np.minimum(y.astype(np.int64), g - 2)
        fx, fy = x - i0, y - j0
        flat = self.packed.reshape(-1)

        def bin_clear(k: np.ndarray) -> np.ndarray:  # bit k of each row, as 0.0 or 1.0
            return ((flat.take(rows * self.row_bytes + (k >> 3)) >> (k & 7)) & 1).astype(float)

        k = i0 * g + j0
        low = bin_clear(k) * (1 - fy) + bin_clear(k + 1) * fy
        high = bin_clear(k + g) * (1 - fy) + bin_clear(k + g + 1) * fy
        return low * (1 - fx) + high * fx
