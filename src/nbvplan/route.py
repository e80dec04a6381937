"""Route: order planned views into a short flight, estimate its time, keep it clear of the mesh.

Frames and units (see DESIGN.md): positions are metres in the local ENU frame of the mesh
(x east, y north, z up); times are seconds.

The flight. The drone climbs straight up from ``home`` to the *climb point* (home raised by
``FlightConfig.takeoff_height_m``), flies straight legs to every view and back to the climb point,
and descends to home. Lengths and times count all of it, the climb and descent included.

Ordering. The views are a travelling-salesman tour through the climb point. Local search
(2-opt, then Or-opt moves of one to three consecutive views, forwards or reversed, until neither
improves) runs from the planned order, from the nearest-neighbour order and from a few random
orders; the shortest result wins, and the planned order is kept unless a tour is strictly
shorter, so the route is never longer than the planned order.

Safety, when a :class:`~nbvplan.scene.Scene` is given:

- Clearance is *exact*: :func:`mesh_distance_m` computes the Euclidean distance from a segment to
  the nearest triangle in float64 (segment-triangle crossing, endpoint-to-triangle and
  segment-to-edge distances), after a prefilter (triangle bounding boxes in a uniform x-y grid,
  built once per scene) that can only drop triangles farther than the clearance. A waypoint or
  a leg passes when that distance is at least ``SafetyConfig.clearance_m``: the capsule of that
  radius around it touches no face.
- Height above the surface beneath comes from a downward ray (``Scene.cast_rays``); the surface
  is the first face below (terrain or canopy), so it is the stricter reading under trees. Legs
  are sampled every ``SafetyConfig.agl_spacing_m``, endpoints included: between samples the
  check is not exact (the clearance check still is). Where no face lies beneath (outside the
  mesh), the mesh's lowest point stands in for the ground, and a waypoint there says so.
- A view that fails is lifted straight up in ``lift_step_m`` steps up to ``max_lift_m`` until
  it passes, else dropped. A failing leg lifts its view ends together (each must still pass as a
  waypoint), else the lower-value end is dropped. Every lift, drop and unfixable problem is a
  :class:`SafetyFinding`; the climb itself cannot move, so a blocked climb is *unresolved*.

The vertical take-off and landing column is checked from twice the clearance above home up to
the climb point: below that the drone is taking off or landing, which the pilot oversees. Home
must be on the ground (relative altitudes count from it): a home below the terrain fails here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from nbvplan.errors import InputError
from nbvplan.scene import Scene

CLIMB_POINT_NAME = "climb point"
"""How findings and legs name the point above home where the flight begins and ends."""

_DISTANCE_TOLERANCE_M = 1e-9
"""Slack on the clearance and height comparisons, so that a waypoint exactly at the limit
passes despite round-off."""

_MAX_PIECE_M = 4.0
"""Legs are cut into pieces at most this long (or twice the clearance, if longer) before the
bounding-box prefilter, so that a long diagonal leg does not pull in the whole mesh."""

_GRID_CELL_M = 2.0
"""Side of the prefilter's grid cells in metres (larger for meshes over 512 m across)."""
_GRID_MAX_CELLS = 256
"""Most cells along each side of the prefilter's grid."""


@dataclass(frozen=True)
class FlightConfig:
    """How the drone flies; the defaults suit a small multirotor on a careful survey."""

    cruise_speed_m_s: float = 5.0
    """Horizontal speed between waypoints in m/s; in (0, 30]."""
    vertical_speed_m_s: float = 2.0
    """Climb and descent speed in m/s; in (0, 10]. A leg's time is its horizontal length over
    the cruise speed plus its height change over this speed (no overlap: conservative)."""
    hover_per_photo_s: float = 2.0
    """Hover time at each view for its photo, in seconds; in [0, 600]."""
    gimbal_settle_s: float = 1.0
    """Time for the gimbal to settle before each photo, in seconds; in [0, 60]."""
    takeoff_height_m: float = 20.0
    """Height of the climb point above home in metres, where the first leg starts and the last
    ends; in [1, 500]."""
    max_flight_time_s: float | None = None
    """Battery budget: the longest flight allowed, in seconds, or None for no limit; in
    (0, 86400]. Over budget, the lowest-value views are dropped first."""
    restarts: int = 8
    """Random initial orders the local search tries besides the planned and nearest-neighbour
    orders; in [0, 1000]."""

    def __post_init__(self) -> None:
        _check_range("cruise_speed_m_s", self.cruise_speed_m_s, 0.0, 30.0, low_open=True)
        _check_range("vertical_speed_m_s", self.vertical_speed_m_s, 0.0, 10.0, low_open=True)
        _check_range("hover_per_photo_s", self.hover_per_photo_s, 0.0, 600.0)
        _check_range("gimbal_settle_s", self.gimbal_settle_s, 0.0, 60.0)
        _check_range("takeoff_height_m", self.takeoff_height_m, 1.0, 500.0)
        if self.max_flight_time_s is not None:
            _check_range("max_flight_time_s", self.max_flight_time_s, 0.0, 86400.0,
                         low_open=True)
        if (isinstance(self.restarts, bool) or not isinstance(self.restarts, int | np.integer)
                or not 0 <= self.restarts <= 1000):
            raise InputError("", "restarts", f"must be an integer in [0, 1000], "
                             f"got {self.restarts!r}")


@dataclass(frozen=True)
class SafetyConfig:
    """How far the flight keeps from the mesh, and how hard it tries to fix a view that does not."""

    clearance_m: float = 3.0
    """Smallest distance in metres from any waypoint or leg to any face; in (0, 100]."""
    min_agl_m: float = 5.0
    """Smallest height in metres above the surface beneath, along the whole flight; in
    [0, 500]."""
    max_lift_m: float = 10.0
    """Largest total lift of one view in metres before it is dropped; in [0, 500]."""
    lift_step_m: float = 0.5
    """Lift increment in metres; in (0, 50]."""
    agl_spacing_m: float = 1.0
    """Spacing in metres of the height samples along each leg; in [0.05, 100]."""

    def __post_init__(self) -> None:
        _check_range("clearance_m", self.clearance_m, 0.0, 100.0, low_open=True)
        _check_range("min_agl_m", self.min_agl_m, 0.0, 500.0)
        _check_range("max_lift_m", self.max_lift_m, 0.0, 500.0)
        _check_range("lift_step_m", self.lift_step_m, 0.0, 50.0, low_open=True)
        _check_range("agl_spacing_m", self.agl_spacing_m, 0.05, 100.0)


@dataclass(frozen=True)
class SafetyFinding:
    """One safety problem and what was done about it."""

    view: str
    """The view acted on (or :data:`CLIMB_POINT_NAME` for the climb)."""
    problem: str
    """What failed, with the numbers, e.g. ``leg nbv_02 -> nbv_05 passes 1.2 m from the mesh``."""
    action: str
    """What was done: ``lifted 1.5 m``, ``dropped``, ``kept: ...`` or ``none: ...``."""
    resolved: bool = True
    """False when nothing could be done: the flight is not safe as planned."""


@dataclass(frozen=True)
class DroppedView:
    """A view left out of the flight."""

    index: int
    """Index of the view in the input."""
    name: str
    reason: str
    """``battery: ...`` or ``safety: ...``."""


@dataclass(frozen=True, eq=False)
class Route:
    """An ordered, checked flight over some of the input views."""

    names: tuple[str, ...]
    """Names of the input views, in input (planned) order."""
    order: tuple[int, ...]
    """Indices into the input of the views flown, in flight order."""
    positions_w: np.ndarray
    """(N, 3) float64, metres, world frame: every input view's position after its lifts."""
    lifts_m: np.ndarray
    """(N,) float64: how far each input view was lifted (0 for most)."""
    home_w: np.ndarray
    """(3,) float64: take-off and landing point."""
    climb_w: np.ndarray
    """(3,) float64: the climb point above home."""
    planned_length_m: float
    """Flight length through the flown views in planned order."""
    length_m: float
    """Flight length in route order; never above ``planned_length_m``."""
    flight_time_s: float
    """Estimated flight time in route order, photos included."""
    flight: FlightConfig
    """The configuration the route was planned with."""
    dropped: tuple[DroppedView, ...]
    findings: tuple[SafetyFinding, ...]

    @property
    def waypoints_w(self) -> np.ndarray:
        """(len(order) + 4, 3) float64: home, climb point, the views in order, climb point, home."""
        return _flight_points(self.home_w, self.climb_w, self.positions_w[list(self.order)])

    @property
    def saved_m(self) -> float:
        """How much shorter the route is than the planned order, in metres (>= 0)."""
        return self.planned_length_m - self.length_m

    @property
    def saved_fraction(self) -> float:
        """``saved_m`` as a fraction of the planned length (0 when that is 0)."""
        return self.saved_m / self.planned_length_m if self.planned_length_m > 0 else 0.0

    @property
    def unresolved(self) -> tuple[SafetyFinding, ...]:
        """The findings nothing could fix."""
        return tuple(f for f in self.findings if not f.resolved)


# --- lengths and times -----------------------------------------------------------------------


def path_length_m(points_w: np.ndarray) -> float:
    """Length in metres of the polyline through ``points_w`` ((M, 3) float, metres)."""
    points = np.asarray(points_w, dtype=np.float64)
    if len(points) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def flight_time_s(points_w: np.ndarray, n_photos: int, config: FlightConfig) -> float:
    """Estimated time in seconds to fly the polyline ``points_w`` and take ``n_photos`` photos.

    Each leg takes its horizontal length over ``cruise_speed_m_s`` plus its height change over
    ``vertical_speed_m_s``; each photo adds ``hover_per_photo_s + gimbal_settle_s``.
    """
    steps = np.diff(np.asarray(points_w, dtype=np.float64), axis=0)
    horizontal = np.linalg.norm(steps[:, :2], axis=1).sum()
    vertical = np.abs(steps[:, 2]).sum()
    return float(horizontal / config.cruise_speed_m_s + vertical / config.vertical_speed_m_s
                 + n_photos * (config.hover_per_photo_s + config.gimbal_settle_s))


def _flight_points(home_w: np.ndarray, climb_w: np.ndarray, views_w: np.ndarray) -> np.ndarray:
    return np.vstack([home_w, climb_w, np.reshape(views_w, (-1, 3)), climb_w, home_w])


# --- ordering --------------------------------------------------------------------------------


def order_views(positions_w: np.ndarray, start_w: np.ndarray, rng: np.random.Generator,
                restarts: int = 8) -> np.ndarray:
    """A short closed tour start -> views -> start, never longer than the input order.

    Parameters
    ----------
    positions_w : (N, 3) float, metres, world frame: the views in planned order
    start_w : (3,) float: where the tour starts and ends (the climb point)
    rng : seeds the random initial orders
    restarts : how many random initial orders to try besides planned and nearest neighbour

    Returns
    -------
    (N,) int64: a permutation of ``range(N)``, the flight order. It is the identity unless
    another order is strictly shorter.
    """
    positions = np.asarray(positions_w, dtype=np.float64).reshape(-1, 3)
    n = len(positions)
    identity = np.arange(n)
    if n <= 2:
        return identity  # every order has the same length
    nodes = np.vstack([np.asarray(start_w, dtype=np.float64), positions])
    distance = np.linalg.norm(nodes[:, None, :] - nodes[None, :, :], axis=2)
    starts = [identity, _nearest_neighbour(distance)]
    starts += [rng.permutation(n) for _ in range(restarts)]
    planned_length = _tour_length(identity + 1, distance)
    best, best_length = identity, planned_length
    for initial in starts:
        tour = _local_search(np.concatenate([[0], initial + 1]), distance)
        length = _tour_length(tour[1:], distance)
        if length < best_length:
            best, best_length = tour[1:] - 1, length
    return best.astype(np.int64)


def _tour_length(views: np.ndarray, distance: np.ndarray) -> float:
    """Closed tour 0 -> views -> 0 over node ids (0 = start)."""
    path = np.concatenate([[0], views, [0]])
    return float(distance[path[:-1], path[1:]].sum())


def _nearest_neighbour(distance: np.ndarray) -> np.ndarray:
    n = len(distance) - 1
    unvisited = np.ones(n + 1, dtype=bool)
    unvisited[0] = False
    current, order = 0, []
    for _ in range(n):
        candidates = np.where(unvisited, distance[current], np.inf)
        current = int(np.argmin(candidates))
        unvisited[current] = False
        order.append(current - 1)
    return np.array(order)


def _local_search(tour: np.ndarray, distance: np.ndarray) -> np.ndarray:
    """2-opt and Or-opt until neither improves; ``tour`` is a cycle of node ids with 0 first."""
    tour = tour.copy()
    while True:
        improved = _two_opt(tour, distance)
        improved = _or_opt(tour, distance) or improved
        if not improved:
            return tour


_IMPROVEMENT_M = 1e-9
"""A move must shorten the tour by more than this to count, so that round-off cannot cycle."""


def _two_opt(tour: np.ndarray, distance: np.ndarray) -> bool:
    """Reverse tour[i..j] while that shortens the cycle; in place. True if anything changed."""
    m = len(tour)
    improved_any = False
    improved = True
    while improved:
        improved = False
        for i in range(1, m - 1):
            j = np.arange(i + 1, m)
            a, b = tour[i - 1], tour[i]
            c, d = tour[j], tour[(j + 1) % m]
            delta = distance[a, c] + distance[b, d] - distance[a, b] - distance[c, d]
            k = int(np.argmin(delta))
            if delta[k] < -_IMPROVEMENT_M:
                tour[i:j[k] + 1] = tour[i:j[k] + 1][::-1].copy()
                improved = improved_any = True
    return improved_any


def _or_opt(tour: np.ndarray, distance: np.ndarray) -> bool:
    """Move runs of 1-3 nodes (forwards or reversed) elsewhere while that shortens the cycle."""
    improved_any = False
    improved = True
    while improved:
        improved = False
        for run in (1, 2, 3):
            m = len(tour)
            if m - 1 <= run:
                continue
            for i in range(1, m - run + 1):
                segment = tour[i:i + run]
                before, after = tour[i - 1], tour[(i + run) % m]
                rest = np.concatenate([tour[:i], tour[i + run:]])
                gain = (distance[before, segment[0]] + distance[segment[-1], after]
                        - distance[before, after])
                u, v = rest, np.roll(rest, -1)
                forward = distance[u, segment[0]] + distance[segment[-1], v] - distance[u, v]
                backward = distance[u, segment[-1]] + distance[segment[0], v] - distance[u, v]
                costs = np.minimum(forward, backward)
                k = int(np.argmin(costs))
                if costs[k] < gain - _IMPROVEMENT_M:
                    piece = segment if forward[k] <= backward[k] else segment[::-1]
                    tour[:] = np.concatenate([rest[:k + 1], piece, rest[k + 1:]])
                    improved = improved_any = True
                    break
            if improved:
                break
    return improved_any


# --- clearance -------------------------------------------------------------------------------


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


# --- the whole flight ------------------------------------------------------------------------


def plan_route(names: Sequence[str], positions_w: np.ndarray, values: np.ndarray,
               rng: np.random.Generator, home_w=(0.0, 0.0, 0.0),
               flight: FlightConfig | None = None, scene: Scene | None = None,
               safety: SafetyConfig | None = None) -> Route:
    """Order the views into a flight; with a scene, make every waypoint and leg safe.

    Parameters
    ----------
    names : (N,) view names, in planned order
    positions_w : (N, 3) float, metres, world frame, in planned order
    values : (N,) float: what each view is worth (its fitness, or how many vertices it newly
        sees); the battery budget drops the lowest first (the later one on a tie), and a failing
        leg drops its lower-value end
    rng : seeds the random restarts of the ordering
    home_w : (3,) float: take-off and landing point
    flight, safety : configurations (defaults when None); ``safety`` is used only with a scene
    scene : the mesh to keep clear of, or None to skip the safety checks

    Raises
    ------
    InputError
        Shapes or values that do not fit (names the argument).
    """
    flight = FlightConfig() if flight is None else flight
    safety = SafetyConfig() if safety is None else safety
    names = tuple(str(name) for name in names)
    positions = _finite_array(positions_w, "positions_w", (len(names), 3))
    values = _finite_array(values, "values", (len(names),))
    home = _finite_array(home_w, "home_w", (3,))
    climb = home + np.array([0.0, 0.0, flight.takeoff_height_m])
    state = _FlightState(names, positions.copy(), values, home, climb, flight, safety, scene)
    if scene is not None:
        state.check_climb()
        state.check_waypoints()
    order = state.settle(rng)
    flown = np.array(sorted(order), dtype=np.int64)
    planned = _flight_points(home, climb, state.positions[flown])
    flown_points = _flight_points(home, climb, state.positions[order])
    return Route(
        names=names, order=tuple(int(i) for i in order), positions_w=state.positions,
        lifts_m=state.lifts, home_w=home, climb_w=climb,
        planned_length_m=path_length_m(planned), length_m=path_length_m(flown_points),
        flight_time_s=flight_time_s(flown_points, len(order), flight), flight=flight,
        dropped=tuple(state.dropped), findings=tuple(state.findings))


class _FlightState:
    """The views still in the flight, their lifts, and what happened to them."""

    def __init__(self, names, positions, values, home, climb, flight, safety, scene):
        self.names, self.positions, self.values = names, positions, values
        self.home, self.climb, self.flight, self.safety, self.scene = (home, climb, flight,
                                                                         safety, scene)
        self.lifts = np.zeros(len(names))
        self.active = list(range(len(names)))
        self.findings: list[SafetyFinding] = []
        self.dropped: list[DroppedView] = []

    # waypoints

    def point_problems(self, points: np.ndarray) -> list[str | None]:
        """Per point: None if it keeps the clearance and the height, else what is wrong."""
        clearance, min_agl = self.safety.clearance_m, self.safety.min_agl_m
        distance = mesh_distance_m(self.scene, points, points, clearance)
        height, _ = height_above_surface_m(self.scene, points)
        problems: list[str | None] = []
        for d, h in zip(distance, height, strict=True):
            if d < clearance - _DISTANCE_TOLERANCE_M:
                problems.append(f"{d:.2f} m from the mesh (clearance {clearance:g} m)")
            elif h < min_agl - _DISTANCE_TOLERANCE_M:
                problems.append(f"{h:.2f} m above the surface beneath (minimum {min_agl:g} m)")
            else:
                problems.append(None)
        return problems

    def check_climb(self) -> None:
        bottom = self.home + np.array([0.0, 0.0, 2.0 * self.safety.clearance_m])
        problem = self.point_problems(self.climb[None])[0]
        if problem is None and bottom[2] < self.climb[2]:
            distance = mesh_distance_m(self.scene, bottom[None], self.climb[None],
                                       self.safety.clearance_m)[0]
            if distance < self.safety.clearance_m - _DISTANCE_TOLERANCE_M:
                problem = (f"the take-off climb passes {distance:.2f} m from the mesh "
                           f"(clearance {self.safety.clearance_m:g} m)")
        if problem is not None:
            self.findings.append(SafetyFinding(
                CLIMB_POINT_NAME, f"climb point at z = {self.climb[2]:.1f} m: {problem}",
                "none: choose another home or take-off height", resolved=False))

    def check_waypoints(self) -> None:
        """Lift each failing view to the first height that passes, or drop it."""
        step, max_lift = self.safety.lift_step_m, self.safety.max_lift_m
        levels = np.arange(0.0, max_lift + 1e-9, step)
        indices = np.array(self.active)
        if len(indices) == 0:
            return
        raised = np.repeat(self.positions[indices], len(levels), axis=0)
        raised[:, 2] += np.tile(levels, len(indices))
        problems = self.point_problems(raised)
        _, beneath = height_above_surface_m(self.scene, self.positions[indices])
        for row, index in enumerate(indices):
            mine = problems[row * len(levels):(row + 1) * len(levels)]
            if not beneath[row]:
                self.findings.append(SafetyFinding(
                    self.names[index], "no face beneath (outside the mesh)",
                    "kept: its height is checked against the mesh's lowest point"))
            if mine[0] is None:
                continue
            passing = [k for k, problem in enumerate(mine) if problem is None]
            if passing:
                lift = levels[passing[0]]
                self.lift(index, lift)
                self.findings.append(SafetyFinding(self.names[index], f"waypoint {mine[0]}",
                                                   f"lifted {lift:g} m"))
            else:
                self.drop(index, f"waypoint {mine[0]}",
                          f"still failing {max_lift:g} m higher")

    def lift(self, index: int, lift_m: float) -> None:
        self.positions[index, 2] += lift_m
        self.lifts[index] += lift_m

    def drop(self, index: int, problem: str, why: str) -> None:
        self.active.remove(index)
        self.findings.append(SafetyFinding(self.names[index], problem, f"dropped: {why}"))
        self.dropped.append(DroppedView(index, self.names[index], f"safety: {problem}"))

    # the flight as a whole

    def settle(self, rng: np.random.Generator) -> list[int]:
        """Order, keep the battery budget, fix legs; repeat until nothing changes."""
        steps = self.safety.max_lift_m / self.safety.lift_step_m
        for _ in range(int(len(self.names) * (steps + 2)) + 2):
            active = np.array(self.active, dtype=np.int64)
            order = active[order_views(self.positions[active], self.climb, rng,
                                       self.flight.restarts)]
            if self.over_budget(order):
                continue
            if self.scene is None or not self.fix_first_leg(order):
                return [int(i) for i in order]
        raise RuntimeError("the route did not settle")  # unreachable: every pass lifts or drops

    def over_budget(self, order: np.ndarray) -> bool:
        """Drop the lowest-value view if the flight is over the battery budget."""
        budget = self.flight.max_flight_time_s
        if budget is None or len(order) == 0:
            return False
        points = _flight_points(self.home, self.climb, self.positions[order])
        time_s = flight_time_s(points, len(order), self.flight)
        if time_s <= budget:
            return False
        # Lowest value first; among equals the later-planned view.
        index = min(self.active, key=lambda i: (self.values[i], -i))
        self.active.remove(index)
        self.dropped.append(DroppedView(index, self.names[index],
                                        f"battery: {time_s:.0f} s > {budget:g} s"))
        return True

    def leg_problems(self, starts: np.ndarray, ends: np.ndarray) -> list[str | None]:
        clearance, min_agl = self.safety.clearance_m, self.safety.min_agl_m
        distance = mesh_distance_m(self.scene, starts, ends, clearance)
        problems: list[str | None] = []
        for start, end, d in zip(starts, ends, distance, strict=True):
            n = max(2, math.ceil(np.linalg.norm(end - start) / self.safety.agl_spacing_m) + 1)
            samples = start + np.linspace(0.0, 1.0, n)[:, None] * (end - start)
            height = height_above_surface_m(self.scene, samples)[0].min()
            if d < clearance - _DISTANCE_TOLERANCE_M:
                problems.append(f"passes {d:.2f} m from the mesh (clearance {clearance:g} m)")
            elif height < min_agl - _DISTANCE_TOLERANCE_M:
                problems.append(f"comes {height:.2f} m above the surface beneath "
                                f"(minimum {min_agl:g} m)")
            else:
                problems.append(None)
        return problems

    def fix_first_leg(self, order: np.ndarray) -> bool:
        """Fix the first failing leg by lifting its view ends, else dropping one; True if any."""
        nodes = [None, *(int(i) for i in order), None]  # None = the climb point
        points = np.vstack([self.climb, self.positions[order], self.climb])
        problems = self.leg_problems(points[:-1], points[1:])
        for leg, problem in enumerate(problems):
            if problem is None:
                continue
            ends = [i for i in (nodes[leg], nodes[leg + 1]) if i is not None]
            if not ends:
                continue  # climb point to itself: nothing to fly
            label = " -> ".join(CLIMB_POINT_NAME if i is None else self.names[i]
                                for i in (nodes[leg], nodes[leg + 1]))
            lift = self.lift_leg(ends, points[leg], points[leg + 1], nodes[leg], nodes[leg + 1])
            if lift is not None:
                for i in ends:
                    self.findings.append(SafetyFinding(self.names[i], f"leg {label} {problem}",
                                                       f"lifted {lift:g} m"))
            else:
                worst = min(ends, key=lambda i: (self.values[i], -i))
                self.drop(worst, f"leg {label} {problem}",
                          f"lifting by up to {self.safety.max_lift_m:g} m did not clear it")
            return True
        return False

    def lift_leg(self, ends, start, end, start_node, end_node) -> float | None:
        """Lift the view ends of one leg together until it passes; the lift, or None."""
        step = self.safety.lift_step_m
        budget = min(self.safety.max_lift_m - self.lifts[i] for i in ends)
        lift = step
        while lift <= budget + 1e-9:
            a, b = start.copy(), end.copy()
            if start_node is not None:
                a[2] += lift
            if end_node is not None:
                b[2] += lift
            raised = np.array([p for p, node in ((a, start_node), (b, end_node))
                               if node is not None])
            if any(p is not None for p in self.point_problems(raised)):
                return None  # lifting runs the view into something above it
            if self.leg_problems(a[None], b[None])[0] is None:
                for i in ends:
                    self.lift(i, lift)
                return lift
            lift += step
        return None


def _finite_array(value, name: str, shape: tuple[int, ...]) -> np.ndarray:
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("", name, f"must be numbers of shape {shape}") from None
    if array.shape != shape:
        raise InputError("", name, f"expected shape {shape}, got {array.shape}")
    if not np.isfinite(array).all():
        raise InputError("", name, "must be finite")
    return array


def _check_range(name: str, value: object, low: float, high: float,
                 low_open: bool = False) -> None:
    ok = (isinstance(value, int | float | np.integer | np.floating)
          and not isinstance(value, bool) and math.isfinite(float(value))
          and (low < value if low_open else low <= value) and value <= high)
    if not ok:
        bracket = "(" if low_open else "["
        raise InputError("", name, f"must be a number in {bracket}{low:g}, {high:g}], "
                         f"got {value!r}")
