"""Exact visibility of mesh vertices from cameras: frustum cull, then segment occlusion queries.

Vertex i is visible from camera C when it projects inside C's image (in front of the camera)
and the segment from C's centre to the vertex, shortened by a small relative epsilon so that the
vertex's own faces do not count, crosses no face of the mesh.

The default search estimates visibility instead, from the scene's :class:`DepthTable`: per
vertex and direction bin, the distance to the first face, which answers for a camera anywhere.
Batches run on one pool of threads per process (:func:`shared_pool`).
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

import numpy as np
from threadpoolctl import threadpool_limits

from nbvplan.camera import Camera, pixel_footprint_m
from nbvplan.checks import check_number
from nbvplan.errors import InputError
from nbvplan.scene import DEFAULT_SEGMENT_EPSILON, Scene

T = TypeVar("T")


MIN_DEPTH_M = 1e-3
"""Vertices nearer than this along the viewing direction are outside the image."""

CELL_SIZE_M = 2.0
"""Edge of the cubic cells that the frustum cull rejects wholesale."""

DEFAULT_TABLE_GRID = 16
"""Depth table resolution: G x G octahedral direction bins over the whole sphere (about
13 degrees across a bin at G = 16). On 4 default forests (20-view J_v plans, the
terrain-following band and a fixed band above the canopy), G = 16, 24 and 32 reached the same
exact J_v within 1 % (no order between them), with 2.2 M, 4.4 M and 7.1 M rays cast."""

TABLE_RAY_START_M = 3e-3
"""Depth table rays start this far from their vertex, clear of the vertex's own faces (the
exact segments end about as far short of theirs: 1e-4 of a 30 m segment)."""

_POOLS: dict[int, ThreadPoolExecutor] = {}
_POOLS_LOCK = threading.Lock()
_IN_POOL = threading.local()
# A forked child has none of its parent's threads: it starts its own pools.
os.register_at_fork(after_in_child=_POOLS.clear)


def shared_pool(n_threads: int) -> ThreadPoolExecutor:
    """The process's pool of ``n_threads`` worker threads, created once: starting threads
    for every batch cost more than scoring a small batch (0.7 s over a 5-view plan)."""
    with _POOLS_LOCK:
        pool = _POOLS.get(n_threads)
        if pool is None:
            pool = _POOLS[n_threads] = ThreadPoolExecutor(
                max_workers=n_threads, thread_name_prefix="nbvplan",
                initializer=lambda: setattr(_IN_POOL, "active", True))
        return pool


def run_threads(items: Sequence, work: Callable[[object], T], n_threads: int) -> list[T]:
    """``work(item)`` for each item on the shared pool (in this thread when ``n_threads`` is
    1, for fewer than 2 items, or when already inside a pool thread); results in order."""
    items = list(items)
    if n_threads == 1 or len(items) < 2 or getattr(_IN_POOL, "active", False):
        return [work(item) for item in items]
    return list(shared_pool(n_threads).map(work, items))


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
    max_gsd_m : the resolution rule, metres; None = off (the paper's rule). A camera sees a
        vertex only where its ground sample distance there (:func:`nbvplan.camera.
        pixel_footprint_m`, with the scene's vertex normals) is at most this, on the exact
        path (:meth:`visible` and everything built on it) and the depth table's
        (:meth:`estimated_visible`, the kernels through :attr:`sorted_normals_w`) alike
    """

    def __init__(self, scene: Scene, vertex_ids: np.ndarray | None = None,
                 epsilon: float = DEFAULT_SEGMENT_EPSILON, n_threads: int | None = None,
                 max_gsd_m: float | None = None):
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
        self.max_gsd_m = (None if max_gsd_m is None else
                          check_number("max_gsd_m", max_gsd_m, 0.0, low_open=True))
        self._sorted_normals_w = (np.zeros((0, 3)) if max_gsd_m is None else
                                  np.ascontiguousarray(
                                      scene.vertex_normals()[self._sorted_vertex_ids]))

    @property
    def sorted_normals_w(self) -> np.ndarray:
        """(K, 3) float64 unit vertex normals in cell order (zero where ill-defined), world
        frame; (0, 3) when the resolution rule is off."""
        return self._sorted_normals_w

    def _resolved(self, camera: Camera, rows: np.ndarray, offsets: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
        """The rows (and offsets) of :meth:`_frustum_rows` where the camera's ground sample
        distance is at most ``max_gsd_m``; all of them when the rule is off."""
        if self.max_gsd_m is None or len(rows) == 0:
            return rows, offsets
        rotation = camera.rotation_cam_from_world
        gsd = pixel_footprint_m(offsets @ rotation.T, self._sorted_normals_w[rows] @ rotation.T,
                                camera.intrinsics.focal_px)
        keep = gsd <= self.max_gsd_m
        return rows[keep], offsets[keep]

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
        """(V,) int64 sorted indices (into the subset) of the vertices the camera sees (and, with
        ``max_gsd_m``, resolves finely enough)."""
        # Too coarse vertices are dropped before their rays are cast.
        rows, offsets = self._resolved(camera, *self._frustum_rows(camera))
        if len(rows) == 0:
            return rows
        origin = self.scene.to_engine_frame(camera.center_w)
        # The segment's direction is its float64 offset, rounded once to the engine's float32.
        occluded = self.scene.engine_segments_occluded(origin, offsets.astype(np.float32),
                                                       self.epsilon)
        return np.sort(self._cells.order[rows[~occluded]])

    def estimated_visible(self, camera: Camera, table: DepthTable
                          ) -> tuple[np.ndarray, np.ndarray]:
        """Visibility from the depth table instead of ray queries (the numpy reference of the
        kernel).

        Returns
        -------
        indices : (V,) int64 subset indices of the vertices with a non-zero estimate
        weights : (V,) float64 in (0, 1]: the estimated probability that each is visible
        """
        rows, offsets = self._resolved(camera, *self._frustum_rows(camera))
        weights = table.visible_fraction(self._sorted_vertex_ids[rows], offsets)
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
        with single_threaded_blas():
            return run_threads(items, work, self.n_threads)

    def depth_table(self, grid: int = DEFAULT_TABLE_GRID) -> DepthTable:
        """The scene's depth table with rows for at least these vertices (kept on the scene,
        so that later plans and searches on the same scene reuse the rays already cast)."""
        key = ("depth_table", grid)
        table = self.scene.cache.get(key)
        if table is None:
            table = self.scene.cache.setdefault(key, DepthTable(self.scene, grid))
        table.ensure(self._sorted_vertex_ids)  # in cell order: see DepthTable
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


NOT_CAST = 0
"""Depth table code of a (vertex, bin) whose ray has not been cast yet."""
REQUESTED = 1
"""Depth table code of a (vertex, bin) that a kernel asked for in the current round."""
CLEAR = 255
"""Depth table code of a ray that leaves the mesh."""
DEPTH_NEAREST_M = 0.05
"""Hits nearer than this get code 2: no camera farther away sees the vertex along that bin."""
DEPTH_FARTHEST_M = 5000.0
"""Codes 3..254 step geometrically from ``DEPTH_NEAREST_M`` up to this distance (4.7 % a
step); a hit beyond it counts as this far."""
_DEPTH_RATIO = (DEPTH_FARTHEST_M / DEPTH_NEAREST_M) ** (1.0 / 251.0)
DEPTH_OF_CODE = np.concatenate([[0.0, 0.0, 0.0],
                                DEPTH_NEAREST_M * _DEPTH_RATIO ** np.arange(252.0), [np.inf]])
"""(256,) float64, metres: the distance each code stands for, rounded down (so a camera
nearer than it sees the vertex): 0 for codes 0-2, ``inf`` for :data:`CLEAR`."""


def depth_codes(distance_m: np.ndarray) -> np.ndarray:
    """(M,) uint8 depth table codes of hit distances in metres (``inf``: no hit)."""
    distance = np.asarray(distance_m, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        step = np.floor(np.log(distance / DEPTH_NEAREST_M) / math.log(_DEPTH_RATIO))
    codes = np.where(distance < DEPTH_NEAREST_M, 2, 3 + np.clip(np.nan_to_num(step), 0, 251))
    codes = np.where(np.isinf(distance), CLEAR, codes)
    # Rounding of the logarithm: the code's distance must never exceed the hit's.
    over = (codes < CLEAR) & (DEPTH_OF_CODE[codes.astype(np.int64)] > distance)
    codes = np.where(over, codes - 1, codes)
    return codes.astype(np.uint8)


def octahedral_bins(directions: np.ndarray, grid: int) -> np.ndarray:
    """(M,) int64 bin ``i * G + j`` of directions on the full-sphere octahedral map.

    Parameters
    ----------
    directions : (M, 3) float, any length > 0
    grid : G, bins per side of the map
    """
    d = np.asarray(directions, dtype=np.float64)
    l1 = np.abs(d).sum(axis=1)
    px, py = d[:, 0] / l1, d[:, 1] / l1
    lower = d[:, 2] < 0
    sx, sy = np.where(px >= 0, 1.0, -1.0), np.where(py >= 0, 1.0, -1.0)
    fx, fy = (1.0 - np.abs(py)) * sx, (1.0 - np.abs(px)) * sy
    px, py = np.where(lower, fx, px), np.where(lower, fy, py)
    i = np.minimum(((px + 1.0) * (0.5 * grid)).astype(np.int64), grid - 1)
    j = np.minimum(((py + 1.0) * (0.5 * grid)).astype(np.int64), grid - 1)
    return i * grid + j


class DepthTable:
    """How far each vertex sees along each direction bin: the distance to the first face.

    A camera at distance d from a vertex, in the direction of bin b, sees the vertex when the
    ray from the vertex along b reaches d before it hits a face. So one table per scene answers
    every camera, wherever it stands (above the canopy, below the tree tops, between hills,
    at the margin looking in), exact up to the bin: the ray runs along the bin's centre
    direction, not along the camera's own, and its distance is kept to 4.7 %. Directions map
    to a G x G square by the octahedral map of the whole sphere (about 13 degrees across a
    bin at G = 16); a lookup reads the bin the direction falls in.

    Rows (vertices) are added by :meth:`ensure`; the rays themselves are cast only when a
    lookup needs them (:meth:`cast_requests`, :meth:`fill`): a search looks along a small part
    of the G x G directions of each vertex, so most bins are never cast. Entries are one byte
    (:func:`depth_codes`), so 16 384 rows take 4 MB at G = 16. They are stored bin by bin,
    rows in the order the vertices were added (the cell order of the search's sample): the
    vertices of a cell see a distant camera in the same bin, so a kernel walking a cell reads
    consecutive bytes, not one cache line per vertex.
    """

    def __init__(self, scene: Scene, grid: int = DEFAULT_TABLE_GRID):
        if isinstance(grid, bool) or not isinstance(grid, int) or not 2 <= grid <= 256:
            raise InputError("", "table_grid", f"must be an integer in 2..256, got {grid!r}")
        self.scene = scene
        self.grid = grid
        self.n_bins = grid * grid
        """Bins per row: bin (i, j) is column ``i * G + j``."""
        self.row_of_vertex = np.full(scene.n_vertices, -1, dtype=np.int64)
        """(N,) int64: the table row of each mesh vertex, -1 where it has none yet."""
        self.vertex_of_row = np.zeros(0, dtype=np.int64)
        """(R,) int64: the mesh vertex of each row."""
        self.codes = np.zeros((self.n_bins, 0), dtype=np.uint8)
        """(G * G, R) uint8: the entries, bin-major (see :func:`depth_codes`, ``NOT_CAST``,
        ``REQUESTED``)."""
        self.directions = self.bin_directions(grid).reshape(-1, 3)
        """(G * G, 3) float64 unit directions of the bin centres."""
        self._directions_f32 = self.directions.astype(np.float32)
        self._lift_f32 = (TABLE_RAY_START_M * self.directions).astype(np.float32)
        self.n_cast = 0
        """How many rays have been cast into the table."""
        self._lock = threading.Lock()

    @property
    def n_rows(self) -> int:
        return len(self.vertex_of_row)

    @staticmethod
    def bin_directions(grid: int) -> np.ndarray:
        """(G, G, 3) unit directions of the bin centres over the whole sphere."""
        centres = (np.arange(grid) + 0.5) / grid * 2.0 - 1.0
        px, py = np.meshgrid(centres, centres, indexing="ij")
        pz = 1.0 - np.abs(px) - np.abs(py)
        lower = pz < 0
        fx = (1.0 - np.abs(py)) * np.where(px >= 0, 1.0, -1.0)
        fy = (1.0 - np.abs(px)) * np.where(py >= 0, 1.0, -1.0)
        d = np.stack([np.where(lower, fx, px), np.where(lower, fy, py), pz], axis=-1)
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def ensure(self, vertex_ids: np.ndarray) -> None:
        """Give every listed vertex a row, new rows in the order listed (their rays are cast
        on demand)."""
        with self._lock:
            ids = np.asarray(vertex_ids, dtype=np.int64)
            _, first_seen = np.unique(ids, return_index=True)
            todo = ids[np.sort(first_seen)]
            todo = todo[self.row_of_vertex[todo] < 0]
            if len(todo) == 0:
                return
            first = self.n_rows
            self.codes = np.concatenate([self.codes, np.zeros((self.n_bins, len(todo)),
                                                              dtype=np.uint8)], axis=1)
            self.vertex_of_row = np.concatenate([self.vertex_of_row, todo])
            self.row_of_vertex[todo] = np.arange(first, first + len(todo))

    def rows(self, vertex_ids: np.ndarray) -> np.ndarray:
        """(M,) int64 table rows of mesh vertices that have one."""
        rows = self.row_of_vertex[np.asarray(vertex_ids, dtype=np.int64)]
        if len(rows) and rows.min() < 0:
            raise ValueError("depth table: a vertex was looked up before it had a row")
        return rows

    def cast_requests(self, rows: np.ndarray, bins: np.ndarray,
                      n_threads: int | None = None, chunk: int = 8192) -> None:
        """Cast the rays of the (row, bin) pairs given and store their codes (threads over
        chunks; a pair listed twice is cast twice, to the same value)."""
        rows = np.asarray(rows, dtype=np.int64)
        bins = np.asarray(bins, dtype=np.int64)
        if len(rows) == 0:
            return
        points_e = self.scene.to_engine_frame(self.scene.vertices_m[self.vertex_of_row[rows]])
        codes = np.empty(len(rows), dtype=np.uint8)

        def work(start: int) -> None:
            part = slice(start, min(start + chunk, len(rows)))
            directions = self._directions_f32[bins[part]]
            distance = self.scene.engine_first_hit(points_e[part] + self._lift_f32[bins[part]],
                                                   directions)
            codes[part] = depth_codes(distance.astype(np.float64) + TABLE_RAY_START_M)

        threads = default_thread_count() if n_threads is None else max(1, n_threads)
        run_threads(range(0, len(rows), chunk), work, threads)
        self.codes[bins, rows] = codes
        self.n_cast += len(rows)

    def fill(self, rows: np.ndarray, bins: np.ndarray, n_threads: int | None = None) -> None:
        """Cast whichever of the (row, bin) pairs are not cast yet."""
        rows = np.asarray(rows, dtype=np.int64).ravel()
        bins = np.asarray(bins, dtype=np.int64).ravel()
        missing = self.codes[bins, rows] <= REQUESTED
        if missing.any():
            key = np.unique(rows[missing] * self.n_bins + bins[missing])
            self.cast_requests(key // self.n_bins, key % self.n_bins, n_threads)

    def depth_m(self, rows: np.ndarray, bins: np.ndarray) -> np.ndarray:
        """(M,) float64: the distance the table holds for (row, bin) pairs, rounded down (the
        pairs must be cast)."""
        return DEPTH_OF_CODE[self.codes[np.asarray(bins), np.asarray(rows)]]

    def visible_fraction(self, vertex_ids: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        """(M,) float64, 1.0 where the table says the camera at each offset sees its vertex,
        else 0.0 (the numpy reference of the kernel; casts the bins it needs).

        Parameters
        ----------
        vertex_ids : (M,) mesh vertex ids that have rows
        offsets : (M, 3) vertex minus camera centre, metres (the camera is at ``-offset``
            from its vertex)
        """
        if len(vertex_ids) == 0:
            return np.zeros(0)
        rows = self.rows(vertex_ids)
        offsets = np.asarray(offsets, dtype=np.float64)
        bins = octahedral_bins(-offsets, self.grid)
        self.fill(rows, bins)
        distance = np.linalg.norm(offsets, axis=1)
        return (distance < self.depth_m(rows, bins)).astype(float)
