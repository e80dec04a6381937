"""Exact clearance geometry: distances from segments to a mesh, heights above the surface.

Frames and units (docs/architecture.md): positions are metres in the mesh's frame (x east,
y north, z up).

- :func:`mesh_distance_m` computes the Euclidean distance from a segment to the nearest
  triangle in float64 (segment-triangle crossing, endpoint-to-triangle and segment-to-edge
  distances), after a prefilter (triangle bounding boxes in a uniform x-y grid, built once per
  scene) that can only drop triangles farther than the asked-for cap.
- :func:`height_above_surface_m` casts a downward ray (``Scene.cast_rays``); the surface is the
  first face below (terrain or canopy). Where no face lies beneath (outside the mesh), the
  mesh's lowest point stands in for the ground.
- :func:`surface_heights_m` lists every face a vertical line crosses, top to bottom: the
  canopy and the ground under it, for the checks of the take-off point.
"""

from __future__ import annotations

import math

import numpy as np

from nbvplan.scene import Scene

_MAX_PIECE_M = 4.0
"""Legs are cut into pieces at most this long (or twice the clearance, if longer) before the
bounding-box prefilter, so that a long diagonal leg does not pull in the whole mesh."""

_GRID_CELL_M = 2.0
"""Side of the prefilter's grid cells in metres (larger for meshes over 512 m across)."""
_GRID_MAX_CELLS = 256
"""Most cells along each side of the prefilter's grid."""

def mesh_distance_m(scene: Scene, starts_w: np.ndarray, ends_w: np.ndarray,
                    max_distance_m: float) -> np.ndarray:
    """Exact distance from each segment to the nearest face of the mesh, up to a cap.

    Parameters
    ----------
    scene : the mesh
    starts_w, ends_w : (S, 3) float, metres, mesh frame; a segment may have zero length (a
        point)
    max_distance_m : triangles farther than this are skipped by the prefilter

    Returns
    -------
    (S,) float64: the Euclidean distance in metres where it is at most ``max_distance_m``
    (computed in float64 from the triangles themselves, not sampled), else ``inf``.
    """
    starts = np.asarray(starts_w, dtype=np.float64).reshape(-1, 3)
    ends = np.asarray(ends_w, dtype=np.float64).reshape(-1, 3)
    result = np.full(len(starts), np.inf)
    if len(starts) == 0:
        return result
    grid = _triangle_grid(scene)
    piece_m = max(_MAX_PIECE_M, 2.0 * max_distance_m)
    pairs_piece, pairs_tri, piece_owner, piece_a, piece_b = [], [], [], [], []
    for index, (start, end) in enumerate(zip(starts, ends, strict=True)):
        n_pieces = max(1, math.ceil(np.linalg.norm(end - start) / piece_m))
        cuts = np.linspace(0.0, 1.0, n_pieces + 1)[:, None]
        points = start + cuts * (end - start)
        for a, b in zip(points[:-1], points[1:], strict=True):
            chosen = grid.near(np.minimum(a, b) - max_distance_m,
                               np.maximum(a, b) + max_distance_m)
            if len(chosen) == 0:
                continue
            pairs_piece.append(np.full(len(chosen), len(piece_owner)))
            pairs_tri.append(chosen)
            piece_owner.append(index)
            piece_a.append(a)
            piece_b.append(b)
    if not pairs_piece:
        return result
    piece_index = np.concatenate(pairs_piece)
    tri_index = np.concatenate(pairs_tri)
    a_points, b_points = np.array(piece_a)[piece_index], np.array(piece_b)[piece_index]
    tri = grid.corners[tri_index]
    distance = segment_triangle_distance_m(a_points, b_points, tri[:, 0], tri[:, 1], tri[:, 2])
    per_piece = np.full(len(piece_owner), np.inf)
    np.minimum.at(per_piece, piece_index, distance)
    np.minimum.at(result, np.array(piece_owner), per_piece)
    result[result > max_distance_m] = np.inf
    return result


class _TriangleGrid:
    """Triangles bucketed by the cells of a uniform x-y grid that their bounding boxes touch.

    A query returns every triangle whose bounding box overlaps the query box (and only those),
    so the prefilter never drops a triangle the exact test would need.
    """

    def __init__(self, scene: Scene):
        corners = scene.vertices_m[scene.faces]
        self.corners = corners
        self.lower, self.upper = corners.min(axis=1), corners.max(axis=1)
        self.origin = self.lower[:, :2].min(axis=0)
        extent = float((self.upper[:, :2].max(axis=0) - self.origin).max())
        self.cell_m = max(_GRID_CELL_M, extent / _GRID_MAX_CELLS)
        self.n_cells = int(np.floor(extent / self.cell_m)) + 1
        first = self._cell(self.lower[:, :2])
        last = self._cell(self.upper[:, :2])
        span = last - first + 1
        count = span[:, 0] * span[:, 1]
        triangle = np.repeat(np.arange(len(corners)), count)
        offset = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
        cx = first[triangle, 0] + offset % span[triangle, 0]
        cy = first[triangle, 1] + offset // span[triangle, 0]
        cell = cx * self.n_cells + cy
        order = np.argsort(cell, kind="stable")
        self.triangles = triangle[order]
        self.cell_start = np.searchsorted(cell[order], np.arange(self.n_cells**2 + 1))

    def _cell(self, xy: np.ndarray) -> np.ndarray:
        index = np.floor((xy - self.origin) / self.cell_m).astype(np.int64)
        return np.clip(index, 0, self.n_cells - 1)

    def near(self, query_lower: np.ndarray, query_upper: np.ndarray) -> np.ndarray:
        """(K,) int64: the triangles whose bounding box overlaps the query box."""
        if (np.any(query_upper[:2] < self.origin)
                or np.any(query_lower[:2] > self.origin + self.n_cells * self.cell_m)):
            return np.zeros(0, dtype=np.int64)
        (x0, y0), (x1, y1) = self._cell(query_lower[:2]), self._cell(query_upper[:2])
        # The cells of one grid column are contiguous: one slice per column.
        slices = [self.triangles[self.cell_start[cx * self.n_cells + y0]:
                                 self.cell_start[cx * self.n_cells + y1 + 1]]
                  for cx in range(x0, x1 + 1)]
        candidates = np.unique(np.concatenate(slices))
        inside = ((self.lower[candidates] <= query_upper)
                  & (self.upper[candidates] >= query_lower)).all(axis=1)
        return candidates[inside]


def _triangle_grid(scene: Scene) -> _TriangleGrid:
    """The scene's triangle grid, built once and kept in ``scene.cache``."""
    grid = scene.cache.get(_triangle_grid)
    if grid is None:
        grid = scene.cache[_triangle_grid] = _TriangleGrid(scene)
    return grid


def segment_triangle_distance_m(p: np.ndarray, q: np.ndarray, a: np.ndarray, b: np.ndarray,
                                c: np.ndarray) -> np.ndarray:
    """Exact distance between segments pq and triangles abc, row by row.

    All arguments are (K, 3) float64 in metres. Two convex sets that do not meet are closest at
    a boundary point of one of them, so the distance is 0 where the segment crosses the triangle
    and otherwise the least of: each endpoint to the triangle, and the segment to each edge.

    Returns
    -------
    (K,) float64, metres.
    """
    crosses = _segment_crosses_triangle(p, q, a, b, c)
    candidates = [
        np.linalg.norm(p - _closest_point_on_triangle(p, a, b, c), axis=1),
        np.linalg.norm(q - _closest_point_on_triangle(q, a, b, c), axis=1),
        _segment_segment_distance(p, q, a, b),
        _segment_segment_distance(p, q, b, c),
        _segment_segment_distance(p, q, c, a),
    ]
    return np.where(crosses, 0.0, np.minimum.reduce(candidates))


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", u, v)


def _closest_point_on_triangle(p, a, b, c) -> np.ndarray:
    """(K, 3): the point of each triangle nearest to p, by Voronoi region (Ericson 5.1.5)."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    bp = p - b
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    cp = p - c
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        on_ab = d1 / (d1 - d3)
        on_ac = d2 / (d2 - d6)
        on_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        denominator = va + vb + vc
        v_inside, w_inside = vb / denominator, vc / denominator
    result = a + ab * v_inside[:, None] + ac * w_inside[:, None]
    # The tests of the regions, in reverse order of precedence so that the first match wins.
    regions = [
        ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), b + (c - b) * on_bc[:, None]),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ac * on_ac[:, None]),
        ((d6 >= 0) & (d5 <= d6), c),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ab * on_ab[:, None]),
        ((d3 >= 0) & (d4 <= d3), b),
        ((d1 <= 0) & (d2 <= 0), a),
    ]
    for mask, point in regions:
        result = np.where(mask[:, None], point, result)
    return result


def _segment_segment_distance(p1, q1, p2, q2) -> np.ndarray:
    """(K,) distance between segments p1q1 and p2q2 (Ericson 5.1.9); p1q1 may be a point."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e = _dot(d1, d1), _dot(d2, d2)
    f, c, b = _dot(d2, r), _dot(d1, r), _dot(d1, d2)
    degenerate = a <= 1e-24
    denominator = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denominator > 1e-12 * a * e, np.clip((b * f - c * e) / denominator, 0, 1),
                     0.0)
        t = (b * s + f) / e
        s = np.where(t < 0, np.clip(-c / a, 0, 1), np.where(t > 1, np.clip((b - c) / a, 0, 1), s))
        t = np.clip(t, 0, 1)
    # A point (zero-length first segment): its nearest point on the second one.
    s = np.where(degenerate, 0.0, s)
    t = np.where(degenerate, np.clip(f / e, 0, 1), t)
    return np.linalg.norm((p1 + d1 * s[:, None]) - (p2 + d2 * t[:, None]), axis=1)


def _segment_crosses_triangle(p, q, a, b, c) -> np.ndarray:
    """(K,) bool: segment pq meets the triangle's interior (Moller-Trumbore, t in [0, 1]).

    A segment parallel to the plane is reported as not crossing: if it touches the triangle,
    the endpoint and edge distances are already 0.
    """
    direction, e1, e2 = q - p, b - a, c - a
    h = np.cross(direction, e2)
    det = _dot(e1, h)
    scale = (np.linalg.norm(direction, axis=1) * np.linalg.norm(e1, axis=1)
             * np.linalg.norm(e2, axis=1))
    usable = np.abs(det) > 1e-12 * scale
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse = np.where(usable, 1.0 / det, 0.0)
    s = p - a
    u = inverse * _dot(s, h)
    qv = np.cross(s, e1)
    v = inverse * _dot(direction, qv)
    t = inverse * _dot(e2, qv)
    return usable & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)


def height_above_surface_m(scene: Scene, points_w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Height of each point above the first face straight below it.

    Parameters
    ----------
    points_w : (N, 3) float, metres, mesh frame

    Returns
    -------
    height_m : (N,) float64; where no face lies below, the height above the mesh's lowest point
    beneath_mesh : (N,) bool, False where no face lies below (the fallback was used)
    """
    points = np.asarray(points_w, dtype=np.float64).reshape(-1, 3)
    down = np.broadcast_to(np.array([0.0, 0.0, -1.0]), points.shape)
    face, distance = scene.cast_rays(points, down)
    found = face >= 0
    fallback = points[:, 2] - scene.bounds_m[0, 2]
    return np.where(found, distance, fallback), found


_MAX_SURFACES = 256
"""Most faces :func:`surface_heights_m` follows down one vertical line."""
_STEP_PAST_HIT_M = 1e-3
"""How far below a hit the next downward ray starts: above the ray engine's float32 round-off
at a kilometre from its origin (0.06 mm), far below any feature of a forest."""


def surface_heights_m(scene: Scene, xy_m) -> np.ndarray:
    """Heights of every face the vertical line through ``xy_m`` crosses, highest first.

    Parameters
    ----------
    xy_m : (2,) float, metres, mesh frame

    Returns
    -------
    (K,) float64, metres, mesh frame, descending; empty where the line misses the mesh. The
    last entry is the lowest surface there (the ground, under any canopy); faces closer
    together than a millimetre count once.
    """
    x, y = (float(v) for v in np.asarray(xy_m, dtype=np.float64).reshape(2))
    top = float(scene.bounds_m[1, 2]) + 1.0
    origin = np.array([[x, y, top]])
    down = np.array([[0.0, 0.0, -1.0]])
    heights: list[float] = []
    for _ in range(_MAX_SURFACES):
        face, distance = scene.cast_rays(origin, down)
        if face[0] < 0:
            break
        heights.append(float(origin[0, 2] - distance[0]))
        origin = origin - [[0.0, 0.0, distance[0] + _STEP_PAST_HIT_M]]
    return np.array(heights, dtype=np.float64)
