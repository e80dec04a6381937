"""Sorties: OR-Tools' routing against today's 2-opt/Or-opt on one route, and its time.

For random sets of views over a 80 m x 80 m area (20-40 m up), prints per set the one-sortie
flight time of the solver's own tour and of :func:`nbvplan.flight.order_views` (before
:func:`nbvplan.flight.sorties.split_sorties` keeps the shorter), and the longest of three
sorties and the solver's time for a few solution limits.

Usage: python benchmarks/sorties.py [--sets 6] [--views 24]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from nbvplan.flight import FlightConfig, order_views
from nbvplan.flight.sorties import sortie_time_s, split_sorties

HOME = np.zeros(3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", type=int, default=6)
    parser.add_argument("--views", type=int, default=24)
    args = parser.parse_args()
    flight = FlightConfig()
    climb = HOME + [0.0, 0.0, flight.takeoff_height_m]
    ratios = []
    print("one sortie: flight time of the solver's tour and of 2-opt/Or-opt (s)")
    for seed in range(args.sets):
        rng = np.random.default_rng(seed)
        views = np.column_stack([rng.uniform(-40, 40, (args.views, 2)),
                                 rng.uniform(20, 40, args.views)])
        plan = split_sorties(views, np.ones(args.views), HOME, 1, flight,
                             keep_shorter_local_tour=False, rng=np.random.default_rng(0))
        local = order_views(views, climb, np.random.default_rng(0), flight.restarts)
        local_s = sortie_time_s(HOME, views, local, flight)
        ratios.append(plan.longest_s / local_s)
        print(f"  set {seed}: OR-Tools {plan.longest_s:.1f}, 2-opt/Or-opt {local_s:.1f}")
    print(f"median OR-Tools / 2-opt: {np.median(ratios):.3f} (split_sorties keeps the shorter)")
    print("\nthree sorties: longest sortie (s) and solver time by solution limit")
    for limit in (20, 100, 400):
        longest, seconds = [], []
        for seed in range(args.sets):
            rng = np.random.default_rng(seed)
            views = np.column_stack([rng.uniform(-40, 40, (args.views, 2)),
                                     rng.uniform(20, 40, args.views)])
            start = time.perf_counter()
            plan = split_sorties(views, np.ones(args.views), HOME, 3, flight,
                                 solution_limit=limit, rng=np.random.default_rng(0))
            seconds.append(time.perf_counter() - start)
            longest.append(plan.longest_s)
        print(f"  limit {limit:>3}: longest median {np.median(longest):.1f} s, solver median "
              f"{np.median(seconds):.2f} s")


if __name__ == "__main__":
    main()
