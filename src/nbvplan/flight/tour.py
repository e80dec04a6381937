"""Tour ordering: a short closed flight through the views, never longer than planned.

Frames and units (docs/architecture.md): positions are metres in the mesh's local frame
(x east, y north, z up).

The views are a travelling-salesman tour through a start point (the climb point above home).
Local search (2-opt, then Or-opt moves of one to three consecutive views, forwards or reversed,
until neither improves) runs from the planned order, from the nearest-neighbour order and from
a few random orders; the shortest result wins, and the planned order is kept unless a tour is
strictly shorter, so the route is never longer than the planned order.
"""

from __future__ import annotations

import numpy as np


def path_length_m(points_w: np.ndarray) -> float:
    """Length in metres of the polyline through ``points_w`` ((M, 3) float, metres)."""
    points = np.asarray(points_w, dtype=np.float64)
    if len(points) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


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
