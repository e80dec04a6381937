"""Sorties: the views split over several drones (or batteries), each flight within its budget,
and, for drones flown at the same time, kept apart over their timed paths.

A vehicle-routing problem with a capacity, solved with Google OR-Tools' routing library: K
sorties start and end at the climb point above home (or above each sortie's own home: one per
drone, :func:`split_sorties` with a (K, 3) ``home_w``), every view is flown by exactly one of
them, no sortie's flight time (:func:`~nbvplan.flight.safety.flight_time_s`: the legs, the
climb and descent, and each photo's settle and hover) exceeds the battery budget, and the
longest sortie is as short as it can be (a global span cost), then the total. Views are
dropped only when the K sorties cannot hold them all, each drop costing far more than any
flight, in proportion to the view's value, so the lowest-value views go first.

With one sortie the solver's tour is compared with the 2-opt/Or-opt tour of
:func:`~nbvplan.flight.tour.order_views` and the shorter kept (measured in
``benchmarks/sorties.py``). The solver's search is bounded by a number of solutions, not by
time, so the same input gives the same sorties on any machine.

How the sorties are flown (:data:`SORTIE_MODES`):

- ``sequential`` (the default): one after another: one drone with several batteries, or drones
  that each take off only once the one before has landed. Nothing is shared in the air, and
  every sortie may take off from the same home.
- ``simultaneous``: the drones are launched together, each from its own take-off point (two
  drones cannot take off from one point at once). Each sortie's *timed path*
  (:func:`timed_path`: the climb at the vertical speed, each leg in the time
  :func:`~nbvplan.flight.safety.flight_time_s` gives it, the settle and hover at each view, the
  descent, then standing landed at home) is compared with every other's at the same instants
  (:func:`closest_approach`, exact for piecewise-linear paths), and must keep a minimum
  separation (:data:`DEFAULT_SEPARATION_M`). Where a pair does not, :func:`stack_sorties`
  raises one sortie as a whole (its climb point and every view, in height layers of a fixed
  step) until every pair keeps it, within what the caller allows (the band the plan records,
  else the safety checks' lift limit); what cannot be kept apart is refused, naming the
  sorties. The timeline assumes both drones keep to it; :func:`closest_path_approach` says how
  near the paths come regardless of time, for a drone held up by wind or a pause.

Frames and units (docs/architecture.md): metres in the mesh's frame, seconds.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from nbvplan.checks import check_integer, check_number, finite_array
from nbvplan.errors import InputError
from nbvplan.flight.safety import FlightConfig, flight_time_s
from nbvplan.flight.tour import order_views

_TIME_SCALE = 1000
"""The solver works in integers: milliseconds."""
SOLUTION_LIMIT = 100
"""Solutions the guided local search may visit by default (a bound that does not depend on the
machine's speed, unlike a time limit). On 24 random views in 3 sorties (seeds 3 and 4)
100 took 1-3 s and left the longest sortie within 7 % of what 400 (10 s) found."""


SORTIE_MODES = ("sequential", "simultaneous")
"""How several sorties are flown (see the module docstring)."""

DEFAULT_SEPARATION_M = 10.0
"""Smallest distance in metres two drones flown at the same time keep at every instant. Each may
be some 3 m off its path (the pose errors of the simulator's study, docs/study/pose-noise, and
about twice the +-1.5 m a GNSS multirotor hovers within), and each is up to about 1 m across:
10 m leaves more than twice the 3 + 3 + 1 m they could close."""

STACK_STEP_M = 2.0
"""Height step of the layers :func:`stack_sorties` raises a sortie by, metres."""


@dataclass(frozen=True)
class SortiePlan:
    """The views split over sorties, each in its flight order."""

    sorties: tuple[tuple[int, ...], ...]
    """Per sortie, indices into the views, in flight order; empty sorties are left out."""
    flight_times_s: tuple[float, ...]
    """Per sortie its estimated flight time, home to home."""
    dropped: tuple[int, ...]
    """Views no sortie could hold within the budget, lowest value first."""
    homes: tuple[int, ...] = ()
    """Per sortie, which home it flies from (an index into the homes given; 0 with one)."""

    @property
    def longest_s(self) -> float:
        return max(self.flight_times_s, default=0.0)


def sortie_time_s(home_w: np.ndarray, positions_w: np.ndarray, order, flight: FlightConfig
                  ) -> float:
    """Flight time of one sortie flying ``positions_w[order]`` from ``home_w`` and back."""
    home = np.asarray(home_w, dtype=np.float64)
    climb = home + np.array([0.0, 0.0, flight.takeoff_height_m])
    views = np.asarray(positions_w, dtype=np.float64)[list(order)].reshape(-1, 3)
    points = np.vstack([home, climb, views, climb, home])
    return flight_time_s(points, len(views), flight)


def split_sorties(positions_w, values, home_w, n_sorties: int, flight: FlightConfig,
                  budget_s: float | None = None, *, rng: np.random.Generator,
                  solution_limit: int = SOLUTION_LIMIT,
                  keep_shorter_local_tour: bool = True) -> SortiePlan:
    """Split the views over at most ``n_sorties`` sorties (see the module docstring).

    Parameters
    ----------
    positions_w : (N, 3) float, metres: the views
    values : (N,) float >= 0: what each view is worth; the lowest are dropped first
    home_w : (3,) float, metres: the take-off point of every sortie; or (n_sorties, 3): one per
        sortie (drones launched together, each from its own point)
    n_sorties : how many sorties (drones, or batteries), >= 1
    flight : how the drone flies; ``max_flight_time_s`` is the budget unless ``budget_s``
    budget_s : each sortie's flight-time budget in seconds; None: ``flight.max_flight_time_s``,
        or no limit
    rng : seeds the 2-opt restarts of the one-sortie comparison (the caller's: the core
        never draws from a generator of its own)
    solution_limit : solutions the solver's local search may visit (more: better, slower)
    keep_shorter_local_tour : with one sortie, keep the 2-opt/Or-opt tour where it is shorter
        than the solver's (False: the solver's own, for comparing the two)

    Raises
    ------
    InputError
        Shapes or values that do not fit, naming the argument.
    """
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    check_integer("n_sorties", n_sorties, 1, 1000)
    check_integer("solution_limit", solution_limit, 1)
    n = len(np.asarray(positions_w).reshape(-1, 3)) if np.size(positions_w) else 0
    positions = finite_array("positions_w", positions_w, (n, 3))
    worth = finite_array("values", values, (n,))
    if (worth < 0).any():
        raise InputError("", "values", "must be >= 0")
    shared = np.shape(home_w) == (3,)
    homes = (finite_array("home_w", home_w, (3,))[None] if shared
             else finite_array("home_w", home_w, (n_sorties, 3)))
    budget = flight.max_flight_time_s if budget_s is None else budget_s
    if n == 0:
        return SortiePlan((), (), ())
    climbs = homes + np.array([0.0, 0.0, flight.takeoff_height_m])
    depots = len(climbs)
    nodes = np.vstack([climbs, positions])
    steps = nodes[:, None, :] - nodes[None, :, :]
    leg_s = (np.linalg.norm(steps[..., :2], axis=2) / flight.cruise_speed_m_s
             + np.abs(steps[..., 2]) / flight.vertical_speed_m_s)
    photo_s = flight.hover_per_photo_s + flight.gimbal_settle_s
    # A node's service (its photo) is charged on the arc into it.
    transit = np.rint((leg_s + np.r_[np.zeros(depots), np.full(n, photo_s)][None, :])
                      * _TIME_SCALE).astype(np.int64)
    up_and_down_s = 2.0 * flight.takeoff_height_m / flight.vertical_speed_m_s
    capacity = (int(np.floor((budget - up_and_down_s) * _TIME_SCALE)) if budget is not None
                else int(transit.sum()) + 1)
    if capacity < 0:
        raise InputError("", "budget_s", f"{budget:g} s does not cover the climb to "
                         f"{flight.takeoff_height_m:g} m and back ({up_and_down_s:.0f} s)")

    starts = [0] * n_sorties if shared else list(range(n_sorties))
    manager = pywrapcp.RoutingIndexManager(n + depots, n_sorties, starts, starts)
    routing = pywrapcp.RoutingModel(manager)

    def time_between(from_index: int, to_index: int) -> int:
        return int(transit[manager.IndexToNode(from_index), manager.IndexToNode(to_index)])

    callback = routing.RegisterTransitCallback(time_between)
    routing.SetArcCostEvaluatorOfAllVehicles(callback)
    routing.AddDimension(callback, 0, capacity, True, "time")
    time_dimension = routing.GetDimensionOrDie("time")
    # The longest sortie first: its span costs more than any saving elsewhere could gain.
    time_dimension.SetGlobalSpanCostCoefficient(n + 1)
    # Dropping a view costs more than any set of flights, and more for a more valuable view.
    any_flight = int(transit.sum()) * (n + 2) + 1
    scale = float(worth.max()) or 1.0
    for view in range(n):
        penalty = any_flight * (1 + int(round(1000 * worth[view] / scale)))
        routing.AddDisjunction([manager.NodeToIndex(view + depots)], penalty)

    parameters = pywrapcp.DefaultRoutingSearchParameters()
    parameters.first_solution_strategy = (
        routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC)
    parameters.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH)
    parameters.solution_limit = solution_limit
    parameters.time_limit.seconds = 60  # a safety net only; the solution limit binds first
    solution = routing.SolveWithParameters(parameters)
    if solution is None:
        raise InputError("", "budget_s", "no sortie plan found")

    sorties, owners = [], []
    for vehicle in range(n_sorties):
        index = routing.Start(vehicle)
        order = []
        while not routing.IsEnd(index):
            node = manager.IndexToNode(index)
            if node >= depots:
                order.append(node - depots)
            index = solution.Value(routing.NextVar(index))
        if order:
            sorties.append(order)
            owners.append(0 if shared else vehicle)
    flown = {v for sortie in sorties for v in sortie}
    dropped = sorted((v for v in range(n) if v not in flown), key=lambda v: (worth[v], -v))
    if n_sorties == 1 and sorties and keep_shorter_local_tour:
        # One sortie: keep the solver's tour or the 2-opt/Or-opt one, whichever is shorter.
        own = np.array(sorties[0])
        home = homes[owners[0]]
        local = own[order_views(positions[own], climbs[owners[0]], rng, flight.restarts)]
        if sortie_time_s(home, positions, local, flight) < sortie_time_s(home, positions, own,
                                                                         flight):
            sorties = [local.tolist()]
    times = tuple(sortie_time_s(homes[k], positions, s, flight)
                  for k, s in zip(owners, sorties, strict=True))
    return SortiePlan(tuple(tuple(int(v) for v in s) for s in sorties), times, tuple(dropped),
                      tuple(owners))


# --- drones in the air at the same time ------------------------------------------------------


@dataclass(frozen=True, eq=False)
class TimedPath:
    """Where a drone is from its launch (t = 0) on: piecewise linear between breakpoints, and
    at its last point (landed at home) after the last."""

    times_s: np.ndarray
    """(M,) float64, seconds, nondecreasing, from 0."""
    points_w: np.ndarray
    """(M, 3) float64, metres, mesh frame: where the drone is at each time."""

    @property
    def end_s(self) -> float:
        return float(self.times_s[-1])

    def at(self, times_s) -> np.ndarray:
        """(T, 3) positions at ``times_s`` ((T,) seconds)."""
        times = np.clip(np.asarray(times_s, dtype=np.float64).reshape(-1), 0.0, self.end_s)
        return np.column_stack([np.interp(times, self.times_s, self.points_w[:, axis])
                                for axis in range(3)])


def timed_path(home_w, climb_w, views_w, flight: FlightConfig) -> TimedPath:
    """The timed path of one sortie: from ``home_w`` straight up to ``climb_w``, each view of
    ``views_w`` ((V, 3), flight order) in turn, holding at each for the gimbal settle time and
    the hover per photo, back to the climb point and down to home.

    Each leg takes its horizontal length over the cruise speed plus its height change over the
    vertical speed, as :func:`~nbvplan.flight.safety.flight_time_s` counts it, and the drone
    moves along it at a steady rate: the path ends at that flight time.
    """
    home = finite_array("home_w", home_w, (3,))
    climb = finite_array("climb_w", climb_w, (3,))
    views = np.asarray(views_w, dtype=np.float64).reshape(-1, 3)
    hold_s = flight.gimbal_settle_s + flight.hover_per_photo_s
    times, points = [0.0], [home]
    for k, point in enumerate([climb, *views, climb, home]):
        step = point - points[-1]
        times.append(times[-1] + float(np.linalg.norm(step[:2]) / flight.cruise_speed_m_s
                                       + abs(step[2]) / flight.vertical_speed_m_s))
        points.append(point)
        if 1 <= k <= len(views) and hold_s > 0:
            times.append(times[-1] + hold_s)
            points.append(point)
    return TimedPath(np.array(times), np.array(points))


@dataclass(frozen=True)
class Approach:
    """How near two drones come."""

    distance_m: float
    time_s: float
    """When (on the timeline from the common launch); nan for paths compared untimed."""
    point_w: tuple[float, float, float]
    """Midway between the two drones then, metres, mesh frame."""


def closest_approach(a: TimedPath, b: TimedPath) -> Approach:
    """The smallest distance between two drones launched together, over the whole of both
    flights (each stands at its home once landed), exact: between the breakpoints of either
    path both move linearly, and the distance's minimum on each such interval is closed-form."""
    times = np.union1d(a.times_s, b.times_s)
    pa, pb = a.at(times), b.at(times)
    start = pa[:-1] - pb[:-1]
    change = (pa[1:] - pb[1:]) - start
    squared = np.einsum("ij,ij->i", change, change)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(squared > 0, -np.einsum("ij,ij->i", start, change) / squared, 0.0)
    s = np.clip(s, 0.0, 1.0)
    gaps = np.linalg.norm(start + s[:, None] * change, axis=1) if len(s) else np.zeros(0)
    if len(times) == 1 or not len(gaps):
        gap = float(np.linalg.norm(pa[0] - pb[0]))
        return Approach(gap, 0.0, tuple((pa[0] + pb[0]) / 2.0))
    k = int(np.argmin(gaps))
    when = float(times[k] + s[k] * (times[k + 1] - times[k]))
    mid = (a.at([when])[0] + b.at([when])[0]) / 2.0
    return Approach(float(gaps[k]), when, tuple(float(v) for v in mid))


def closest_path_approach(a: TimedPath, b: TimedPath) -> Approach:
    """The smallest distance between the two paths as lines in space, whatever the time: how
    near the drones could come if one kept to its path but not to the timeline."""
    p0, p1 = a.points_w[:-1], a.points_w[1:]
    q0, q1 = b.points_w[:-1], b.points_w[1:]
    if not len(p0) or not len(q0):
        p0 = p1 = a.points_w[:1] if not len(p0) else p0
        q0 = q1 = b.points_w[:1] if not len(q0) else q0
    rows, cols = np.meshgrid(np.arange(len(p0)), np.arange(len(q0)), indexing="ij")
    rows, cols = rows.ravel(), cols.ravel()
    near_a, near_b = _closest_points(p0[rows], p1[rows], q0[cols], q1[cols])
    gaps = np.linalg.norm(near_a - near_b, axis=1)
    k = int(np.argmin(gaps))
    return Approach(float(gaps[k]), float("nan"),
                    tuple(float(v) for v in (near_a[k] + near_b[k]) / 2.0))


def _closest_points(p0, p1, q0, q1) -> tuple[np.ndarray, np.ndarray]:
    """(K, 3) each: the nearest points of segments p0p1 and q0q1 (either may be a point),
    Ericson's clamped closest-point method (Real-Time Collision Detection, 5.1.9)."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a = np.einsum("ij,ij->i", d1, d1)
    e = np.einsum("ij,ij->i", d2, d2)
    f = np.einsum("ij,ij->i", d2, r)
    c = np.einsum("ij,ij->i", d1, r)
    b = np.einsum("ij,ij->i", d1, d2)
    tiny = 1e-18
    with np.errstate(divide="ignore", invalid="ignore"):
        denominator = a * e - b * b
        s = np.where(denominator > tiny, np.clip((b * f - c * e) / denominator, 0.0, 1.0), 0.0)
        t = (b * s + f) / e
        s = np.where(t < 0.0, np.clip(-c / a, 0.0, 1.0),
                     np.where(t > 1.0, np.clip((b - c) / a, 0.0, 1.0), s))
        t = np.clip(t, 0.0, 1.0)
        point_a, point_b = a <= tiny, e <= tiny
        # Either segment a point: the other's nearest point to it.
        s = np.where(point_b, np.clip(-c / a, 0.0, 1.0), s)
        t = np.where(point_b, 0.0, t)
        t = np.where(point_a, np.clip(f / e, 0.0, 1.0), t)
        s = np.where(point_a, 0.0, s)
        s = np.where(point_a & point_b, 0.0, s)
        t = np.where(point_a & point_b, 0.0, t)
        s, t = np.nan_to_num(s), np.nan_to_num(t)
    return p0 + d1 * s[:, None], q0 + d2 * t[:, None]


@dataclass(frozen=True, eq=False)
class Separation:
    """Sorties flown together, kept apart: how far each was raised and how near each pair comes."""

    raises_m: tuple[float, ...]
    """Per sortie, how far its climb point and views were raised, metres (0 for most)."""
    paths: tuple[TimedPath, ...]
    """Per sortie its timed path, as raised."""
    approaches: tuple[tuple[int, int, Approach], ...]
    """Per pair of sorties (i < j, indices) their closest approach on the common timeline."""

    @property
    def closest(self) -> tuple[int, int, Approach] | None:
        """The pair that comes nearest, or None for a single sortie."""
        return min(self.approaches, key=lambda entry: entry[2].distance_m, default=None)


def stack_sorties(path_of: Callable[[int, float], TimedPath | None], n_sorties: int,
                  separation_m: float = DEFAULT_SEPARATION_M, max_raise_m=None,
                  step_m: float = STACK_STEP_M) -> Separation:
    """Keep sorties launched together at least ``separation_m`` apart at every instant.

    While some pair comes nearer, the later of the pair (else the earlier) is raised as a whole
    by whole steps of ``step_m``, to the least height at which it keeps the separation from
    every other sortie, up to its ``max_raise_m``; heights only grow, so this ends.

    Parameters
    ----------
    path_of : ``path_of(k, raise_m)`` is sortie k's timed path with its climb point and views
        raised by ``raise_m`` metres, or None where that raise is not allowed (above the band,
        unsafe, or losing a view)
    n_sorties : how many sorties
    separation_m : the minimum distance, metres, > 0
    max_raise_m : per sortie the highest raise allowed, metres; None: 0 (check only)
    step_m : the height step of the layers, metres, > 0

    Raises
    ------
    InputError
        ``separation_m``: a pair that no allowed raise keeps apart, naming both sorties (numbered
        from 1), how near they come, when and where.
    """
    check_integer("n_sorties", n_sorties, 1, 1000)
    check_number("separation_m", separation_m, 0.0, 1000.0, low_open=True)
    check_number("step_m", step_m, 0.0, 100.0, low_open=True)
    limits = np.zeros(n_sorties) if max_raise_m is None else np.asarray(max_raise_m, float)
    cache: dict[tuple[int, float], TimedPath | None] = {}

    def path(k: int, raise_m: float) -> TimedPath | None:
        key = (k, round(raise_m, 6))
        if key not in cache:
            cache[key] = path_of(k, raise_m)
        return cache[key]

    raises = [0.0] * n_sorties
    paths = []
    for k in range(n_sorties):
        unraised = path(k, 0.0)
        if unraised is None:
            raise ValueError(f"sortie {k + 1} has no timed path unraised")
        paths.append(unraised)

    def apart(k: int, candidate: TimedPath) -> bool:
        return all(closest_approach(candidate, paths[m]).distance_m >= separation_m
                   for m in range(n_sorties) if m != k)

    while True:
        pairs = [(i, j, closest_approach(paths[i], paths[j]))
                 for i in range(n_sorties) for j in range(i + 1, n_sorties)]
        i, j, worst = min(pairs, key=lambda entry: entry[2].distance_m,
                          default=(0, 0, Approach(np.inf, 0.0, (0.0, 0.0, 0.0))))
        if worst.distance_m >= separation_m:
            return Separation(tuple(raises), tuple(paths), tuple(pairs))
        moved = False
        for k in (j, i):
            levels = np.arange(raises[k] + step_m, limits[k] + 1e-9, step_m)
            for level in levels:
                candidate = path(k, float(level))
                if candidate is not None and apart(k, candidate):
                    raises[k], paths[k], moved = float(level), candidate, True
                    break
            if moved:
                break
        if not moved:
            x, y, z = worst.point_w
            raise InputError("", "separation_m", (
                f"sorties {i + 1} and {j + 1}, launched together, come {worst.distance_m:.1f} m "
                f"apart {worst.time_s:.0f} s after launch near ({x:.1f}, {y:.1f}, {z:.1f}) m, "
                f"under the {separation_m:g} m separation, and raising either within what "
                "its band or the safety checks allow does not keep them apart: fly them one "
                "after another (sequential), or give take-off points farther apart"))
