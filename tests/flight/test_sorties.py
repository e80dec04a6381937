"""Sorties with OR-Tools: every view once, each sortie within its battery, a known optimum."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nbvplan.errors import InputError
from nbvplan.flight import FlightConfig, order_views
from nbvplan.flight.sorties import sortie_time_s, split_sorties

FLIGHT = FlightConfig()  # 5 m/s, 2 m/s vertical, 3 s per photo, climb 20 m
HOME = np.zeros(3)
CORNERS = np.array([[10.0, 10.0, 20.0], [-10.0, -10.0, 20.0], [10.0, -10.0, 20.0],
                    [-10.0, 10.0, 20.0]])


def test_two_sorties_over_a_square_take_adjacent_corners():
    """Four views at the corners of a square around home, at the climb point's height: the
    best two sorties fly two adjacent corners each (a side, not a diagonal)."""
    plan = split_sorties(CORNERS, np.ones(4), HOME, 2, FLIGHT)
    assert plan.dropped == () and sorted(len(s) for s in plan.sorties) == [2, 2]
    for sortie in plan.sorties:
        a, b = CORNERS[list(sortie)]
        assert a[0] == b[0] or a[1] == b[1]  # adjacent
    side_m = 2 * math.hypot(10, 10) + 20
    optimum_s = side_m / 5.0 + 2 * 3.0 + 2 * 20 / 2.0
    assert plan.longest_s == pytest.approx(optimum_s, abs=1e-9)
    assert plan.flight_times_s[0] == pytest.approx(plan.flight_times_s[1], abs=1e-9)


def test_every_view_once_and_every_sortie_within_its_battery():
    rng = np.random.default_rng(3)
    views = np.column_stack([rng.uniform(-40, 40, (24, 2)), rng.uniform(20, 40, 24)])
    values = rng.uniform(1, 10, 24)
    plan = split_sorties(views, values, HOME, 3, FLIGHT, budget_s=160.0, solution_limit=20)
    flown = [v for sortie in plan.sorties for v in sortie]
    assert sorted(flown + list(plan.dropped)) == list(range(24))
    assert len(flown) == len(set(flown))
    assert len(plan.sorties) <= 3
    for sortie, seconds in zip(plan.sorties, plan.flight_times_s, strict=True):
        assert seconds == pytest.approx(sortie_time_s(HOME, views, sortie, FLIGHT))
        assert seconds <= 160.0
    # The same input, the same sorties.
    assert plan == split_sorties(views, values.copy(), HOME, 3, FLIGHT, budget_s=160.0,
                                 solution_limit=20)


def test_views_that_no_sortie_can_hold_are_dropped_lowest_value_first():
    # Four views 30 m out in four directions: one sortie of 60 s holds only some of them.
    views = np.array([[30.0, 0, 20], [-30.0, 0, 20], [0, 30.0, 20], [0, -30.0, 20]])
    values = np.array([4.0, 1.0, 3.0, 2.0])
    plan = split_sorties(views, values, HOME, 1, FLIGHT, budget_s=60.0)
    assert plan.dropped and all(t <= 60.0 for t in plan.flight_times_s)
    kept = set(plan.sorties[0])
    # Whatever was dropped is worth no more than anything kept.
    assert max(values[list(plan.dropped)]) <= min(values[list(kept)])
    assert plan.dropped == tuple(sorted(plan.dropped, key=lambda v: values[v]))


def test_one_sortie_is_never_longer_than_the_local_search_tour():
    rng = np.random.default_rng(7)
    views = np.column_stack([rng.uniform(-50, 50, (15, 2)), np.full(15, 25.0)])
    plan = split_sorties(views, np.ones(15), HOME, 1, FLIGHT, solution_limit=20)
    climb = HOME + [0, 0, FLIGHT.takeoff_height_m]
    local = order_views(views, climb, np.random.default_rng(0), FLIGHT.restarts)
    assert plan.longest_s <= sortie_time_s(HOME, views, local, FLIGHT) + 1e-9


def test_bad_input():
    with pytest.raises(InputError, match="n_sorties"):
        split_sorties(CORNERS, np.ones(4), HOME, 0, FLIGHT)
    with pytest.raises(InputError, match="positions_w"):
        split_sorties(np.full((2, 3), np.nan), np.ones(2), HOME, 1, FLIGHT)
    with pytest.raises(InputError, match="values"):
        split_sorties(CORNERS, -np.ones(4), HOME, 1, FLIGHT)
    with pytest.raises(InputError, match="budget_s"):
        split_sorties(CORNERS, np.ones(4), HOME, 1, FLIGHT, budget_s=10.0)
    assert split_sorties(np.zeros((0, 3)), np.zeros(0), HOME, 2, FLIGHT).sorties == ()
