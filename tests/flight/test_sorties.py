"""Sorties with OR-Tools: every view once, each sortie within its battery, a known optimum."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.random import default_rng

from nbvplan.errors import InputError
from nbvplan.flight import FlightConfig, order_views
from nbvplan.flight.sorties import (
    DEFAULT_SEPARATION_M,
    STACK_STEP_M,
    TimedPath,
    closest_approach,
    closest_path_approach,
    sortie_time_s,
    split_sorties,
    stack_sorties,
    timed_path,
)

FLIGHT = FlightConfig()  # 5 m/s, 2 m/s vertical, 3 s per photo, climb 20 m
HOME = np.zeros(3)
CORNERS = np.array([[10.0, 10.0, 20.0], [-10.0, -10.0, 20.0], [10.0, -10.0, 20.0],
                    [-10.0, 10.0, 20.0]])


def test_two_sorties_over_a_square_take_adjacent_corners():
    """Four views at the corners of a square around home, at the climb point's height: the
    best two sorties fly two adjacent corners each (a side, not a diagonal)."""
    plan = split_sorties(CORNERS, np.ones(4), HOME, 2, FLIGHT, rng=default_rng(0))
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
    plan = split_sorties(views, values, HOME, 3, FLIGHT, budget_s=160.0, solution_limit=20,
                         rng=default_rng(0))
    flown = [v for sortie in plan.sorties for v in sortie]
    assert sorted(flown + list(plan.dropped)) == list(range(24))
    assert len(flown) == len(set(flown))
    assert len(plan.sorties) <= 3
    for sortie, seconds in zip(plan.sorties, plan.flight_times_s, strict=True):
        assert seconds == pytest.approx(sortie_time_s(HOME, views, sortie, FLIGHT))
        assert seconds <= 160.0
    # The same input, the same sorties.
    assert plan == split_sorties(views, values.copy(), HOME, 3, FLIGHT, budget_s=160.0,
                                 solution_limit=20, rng=default_rng(0))


def test_views_that_no_sortie_can_hold_are_dropped_lowest_value_first():
    # Four views 30 m out in four directions: one sortie of 60 s holds only some of them.
    views = np.array([[30.0, 0, 20], [-30.0, 0, 20], [0, 30.0, 20], [0, -30.0, 20]])
    values = np.array([4.0, 1.0, 3.0, 2.0])
    plan = split_sorties(views, values, HOME, 1, FLIGHT, budget_s=60.0, rng=default_rng(0))
    assert plan.dropped and all(t <= 60.0 for t in plan.flight_times_s)
    kept = set(plan.sorties[0])
    # Whatever was dropped is worth no more than anything kept.
    assert max(values[list(plan.dropped)]) <= min(values[list(kept)])
    assert plan.dropped == tuple(sorted(plan.dropped, key=lambda v: values[v]))


def test_one_sortie_is_never_longer_than_the_local_search_tour():
    rng = np.random.default_rng(7)
    views = np.column_stack([rng.uniform(-50, 50, (15, 2)), np.full(15, 25.0)])
    plan = split_sorties(views, np.ones(15), HOME, 1, FLIGHT, solution_limit=20, rng=default_rng(0))
    climb = HOME + [0, 0, FLIGHT.takeoff_height_m]
    local = order_views(views, climb, np.random.default_rng(0), FLIGHT.restarts)
    assert plan.longest_s <= sortie_time_s(HOME, views, local, FLIGHT) + 1e-9


def test_bad_input():
    with pytest.raises(InputError, match="n_sorties"):
        split_sorties(CORNERS, np.ones(4), HOME, 0, FLIGHT, rng=default_rng(0))
    with pytest.raises(InputError, match="positions_w"):
        split_sorties(np.full((2, 3), np.nan), np.ones(2), HOME, 1, FLIGHT, rng=default_rng(0))
    with pytest.raises(InputError, match="values"):
        split_sorties(CORNERS, -np.ones(4), HOME, 1, FLIGHT, rng=default_rng(0))
    with pytest.raises(InputError, match="budget_s"):
        split_sorties(CORNERS, np.ones(4), HOME, 1, FLIGHT, budget_s=10.0, rng=default_rng(0))
    assert split_sorties(np.zeros((0, 3)), np.zeros(0), HOME, 2, FLIGHT,
                         rng=default_rng(0)).sorties == ()


def test_each_sortie_flies_from_its_own_home_when_given_one_per_drone():
    homes = np.array([[-60.0, 0.0, 0.0], [60.0, 0.0, 0.0]])
    views = np.array([[-50.0, 5.0, 20.0], [-45.0, -5.0, 20.0], [45.0, 5.0, 20.0],
                      [50.0, -5.0, 20.0]])
    plan = split_sorties(views, np.ones(4), homes, 2, FLIGHT, rng=default_rng(0))
    assert plan.dropped == () and len(plan.sorties) == 2
    for sortie, home in zip(plan.sorties, plan.homes, strict=True):
        # Each near home flies the two views on its own side.
        assert np.all(np.sign(views[list(sortie), 0]) == np.sign(homes[home, 0]))
    for sortie, home, seconds in zip(plan.sorties, plan.homes, plan.flight_times_s,
                                     strict=True):
        assert seconds == pytest.approx(sortie_time_s(homes[home], views, sortie, FLIGHT))
    with pytest.raises(InputError, match="home_w"):
        split_sorties(views, np.ones(4), homes[:1], 2, FLIGHT, rng=default_rng(0))


def test_a_timed_path_takes_the_flight_time_and_holds_at_each_view():
    views = CORNERS[:2]
    path = timed_path(HOME, HOME + [0, 0, FLIGHT.takeoff_height_m], views, FLIGHT)
    assert path.end_s == pytest.approx(sortie_time_s(HOME, CORNERS, [0, 1], FLIGHT))
    climb_s = FLIGHT.takeoff_height_m / FLIGHT.vertical_speed_m_s
    np.testing.assert_allclose(path.at([climb_s / 2])[0], [0, 0, FLIGHT.takeoff_height_m / 2])
    arrive = climb_s + np.hypot(10, 10) / FLIGHT.cruise_speed_m_s
    hold = FLIGHT.gimbal_settle_s + FLIGHT.hover_per_photo_s
    np.testing.assert_allclose(path.at([arrive, arrive + hold * 0.99]), [views[0], views[0]])
    np.testing.assert_allclose(path.at([path.end_s + 100.0])[0], HOME)  # landed, stays


def test_closest_approach_is_exact_on_the_common_timeline():
    rng = np.random.default_rng(5)
    for _ in range(20):
        a = TimedPath(np.cumsum(np.r_[0.0, rng.uniform(0.1, 5, 6)]), rng.normal(size=(7, 3)) * 10)
        b = TimedPath(np.cumsum(np.r_[0.0, rng.uniform(0.1, 5, 4)]), rng.normal(size=(5, 3)) * 10)
        found = closest_approach(a, b)
        grid = np.linspace(0.0, max(a.end_s, b.end_s), 100001)
        gaps = np.linalg.norm(a.at(grid) - b.at(grid), axis=1)
        assert gaps.min() - 1e-3 <= found.distance_m <= gaps.min() + 1e-9
        assert np.linalg.norm(a.at([found.time_s]) - b.at([found.time_s])) == pytest.approx(
            found.distance_m)
        # Whatever the timing, the paths come at least as near.
        assert closest_path_approach(a, b).distance_m <= found.distance_m + 1e-9


def crossing_paths(raise_m_of):
    """Two sorties whose legs cross at the same instant 20 m up, from homes 80 m apart."""
    flight = FlightConfig()
    homes = [np.array([-40.0, 0.0, 0.0]), np.array([0.0, -40.0, 0.0])]
    views = [np.array([[40.0, 0.0, 20.0]]), np.array([[0.0, 40.0, 20.0]])]

    def path_of(k, raise_m):
        if raise_m > raise_m_of[k]:
            return None
        lift = np.array([0.0, 0.0, raise_m])
        return timed_path(homes[k], homes[k] + [0, 0, flight.takeoff_height_m + raise_m],
                          views[k] + lift, flight)
    return path_of


def test_sorties_that_meet_are_stacked_in_layers_or_refused_naming_them():
    unraised = crossing_paths([0.0, 0.0])
    assert closest_approach(unraised(0, 0.0), unraised(1, 0.0)).distance_m < 1.0
    stacked = stack_sorties(crossing_paths([20.0, 20.0]), 2, 10.0, [20.0, 20.0])
    assert stacked.raises_m[0] == 0.0 and stacked.raises_m[1] > 0.0  # the later one rises
    assert stacked.raises_m[1] % STACK_STEP_M == 0.0
    assert closest_approach(*stacked.paths).distance_m >= 10.0
    assert stacked.closest[2].distance_m >= 10.0
    with pytest.raises(InputError, match="sorties 1 and 2.*under the 10 m separation"):
        stack_sorties(crossing_paths([4.0, 4.0]), 2, 10.0, [4.0, 4.0])
    assert DEFAULT_SEPARATION_M == 10.0
