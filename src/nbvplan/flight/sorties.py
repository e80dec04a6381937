"""Sorties: the views split over several drones (or batteries), each flight within its budget.

A vehicle-routing problem with a capacity, solved with Google OR-Tools' routing library: K
sorties start and end at the climb point above home, every view is flown by exactly one of
them, no sortie's flight time (:func:`~nbvplan.flight.safety.flight_time_s`: the legs, the
climb and descent, and each photo's settle and hover) exceeds the battery budget, and the
longest sortie is as short as it can be (a global span cost), then the total. Views are
dropped only when the K sorties cannot hold them all, each drop costing far more than any
flight, in proportion to the view's value, so the lowest-value views go first.

With one sortie the solver's tour is compared with the 2-opt/Or-opt tour of
:func:`~nbvplan.flight.tour.order_views` and the shorter kept (measured in
``benchmarks/sorties.py``). The solver's search is bounded by a number of solutions, not by
time, so the same input gives the same sorties on any machine.

Frames and units (docs/architecture.md): metres in the mesh's frame, seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nbvplan.checks import check_integer, finite_array
from nbvplan.errors import InputError
from nbvplan.flight.safety import FlightConfig, flight_time_s
from nbvplan.flight.tour import order_views

_TIME_SCALE = 1000
"""The solver works in integers: milliseconds."""
SOLUTION_LIMIT = 100
"""Solutions the guided local search may visit by default (a bound that does not depend on the
machine's speed, unlike a time limit). On 24 random views in 3 sorties (seeds 3 and 4)
100 took 1-3 s and left the longest sortie within 7 % of what 400 (10 s) found."""


@dataclass(frozen=True)
class SortiePlan:
    """The views split over sorties, each in its flight order."""

    sorties: tuple[tuple[int, ...], ...]
    """Per sortie, indices into the views, in flight order; empty sorties are left out."""
    flight_times_s: tuple[float, ...]
    """Per sortie its estimated flight time, home to home."""
    dropped: tuple[int, ...]
    """Views no sortie could hold within the budget, lowest value first."""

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
                  budget_s: float | None = None, rng: np.random.Generator | None = None,
                  solution_limit: int = SOLUTION_LIMIT,
                  keep_shorter_local_tour: bool = True) -> SortiePlan:
    """Split the views over at most ``n_sorties`` sorties (see the module docstring).

    Parameters
    ----------
    positions_w : (N, 3) float, metres: the views
    values : (N,) float >= 0: what each view is worth; the lowest are dropped first
    home_w : (3,) float, metres: the take-off point of every sortie
    n_sorties : how many sorties (drones, or batteries), >= 1
    flight : how the drone flies; ``max_flight_time_s`` is the budget unless ``budget_s``
    budget_s : each sortie's flight-time budget in seconds; None: ``flight.max_flight_time_s``,
        or no limit
    rng : seeds the 2-opt restarts of the one-sortie comparison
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
    home = finite_array("home_w", home_w, (3,))
    budget = flight.max_flight_time_s if budget_s is None else budget_s
    if n == 0:
        return SortiePlan((), (), ())
    rng = np.random.default_rng(0) if rng is None else rng

    climb = home + np.array([0.0, 0.0, flight.takeoff_height_m])
    nodes = np.vstack([climb, positions])
    steps = nodes[:, None, :] - nodes[None, :, :]
    leg_s = (np.linalg.norm(steps[..., :2], axis=2) / flight.cruise_speed_m_s
             + np.abs(steps[..., 2]) / flight.vertical_speed_m_s)
    photo_s = flight.hover_per_photo_s + flight.gimbal_settle_s
    # A node's service (its photo) is charged on the arc into it.
    transit = np.rint((leg_s + np.r_[0.0, np.full(n, photo_s)][None, :]) * _TIME_SCALE)
    transit = transit.astype(np.int64)
    up_and_down_s = 2.0 * flight.takeoff_height_m / flight.vertical_speed_m_s
    capacity = (int(np.floor((budget - up_and_down_s) * _TIME_SCALE)) if budget is not None
                else int(transit.sum()) + 1)
    if capacity < 0:
        raise InputError("", "budget_s", f"{budget:g} s does not cover the climb to "
                         f"{flight.takeoff_height_m:g} m and back ({up_and_down_s:.0f} s)")

    manager = pywrapcp.RoutingIndexManager(n + 1, n_sorties, 0)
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
        routing.AddDisjunction([manager.NodeToIndex(view + 1)], penalty)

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

    sorties = []
    for vehicle in range(n_sorties):
        index = routing.Start(vehicle)
        order = []
        while not routing.IsEnd(index):
            node = manager.IndexToNode(index)
            if node:
                order.append(node - 1)
            index = solution.Value(routing.NextVar(index))
        if order:
            sorties.append(order)
    flown = {v for sortie in sorties for v in sortie}
    dropped = sorted((v for v in range(n) if v not in flown), key=lambda v: (worth[v], -v))
    if n_sorties == 1 and sorties and keep_shorter_local_tour:
        # One sortie: keep the solver's tour or the 2-opt/Or-opt one, whichever is shorter.
        own = np.array(sorties[0])
        local = own[order_views(positions[own], climb, rng, flight.restarts)]
        if sortie_time_s(home, positions, local, flight) < sortie_time_s(home, positions, own,
                                                                         flight):
            sorties = [local.tolist()]
    times = tuple(sortie_time_s(home, positions, s, flight) for s in sorties)
    return SortiePlan(tuple(tuple(int(v) for v in s) for s in sorties), times, tuple(dropped))
