"""Plan quality of the default (sampled) search against the exact one, on a study's forests.

Runs the study's planned methods twice on the same forests and seeds, once with the default
search and once with ``exact=True``, and prints per run and on average: targets seen after the
last view, the exact fitness the views reached (J_v: the sum of the views' gains, each given
the views before it; J_d: the gain in sum log det over the initial cameras) and the planning
time. The issue's bar: targets within 1 (mean), fitness within 2 %.

Usage: python benchmarks/plan_quality.py [--runs 6] [--views 20] [--jobs 2] [--seed 0]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from nbvplan.fitness import CoverageState
from nbvplan.sim import default_intrinsics, initial_nadir_cameras
from nbvplan.sim.study import StudyConfig, make_forest, run_study
from nbvplan.visibility import VertexVisibility


def placed_log_det(scene, cameras) -> float:
    """Sum log det of the information of ``cameras`` on ``scene`` (J_d before planning)."""
    visibility = VertexVisibility(scene)
    state = CoverageState(visibility.points_w)
    for camera, seen in zip(cameras, visibility.visible_batch(cameras), strict=True):
        state.add_view(camera, seen)
    return state.total_log_det


def initial_log_det(config: StudyConfig, run: int) -> float:
    """J_d of the run's initial cameras."""
    forest = make_forest(config, run)
    initial = initial_nadir_cameras(forest, default_intrinsics(), config.nadir_altitude_m)
    return placed_log_det(forest.scene, initial)


def reached_fitness(method: str, fitness: tuple[float, ...], before: float) -> float:
    return sum(fitness) if method == "visibility" else fitness[-1] - before


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=6)
    parser.add_argument("--views", type=int, default=20)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    config = StudyConfig(runs=args.runs, views=args.views, methods=("visibility", "geometry"),
                         seed=args.seed)
    results = {}
    for exact in (False, True):
        start = time.perf_counter()
        planner = dataclasses.replace(config.planner, exact=exact)
        results[exact] = run_study(dataclasses.replace(config, planner=planner), jobs=args.jobs)
        print(f"{'exact' if exact else 'default'} study: {time.perf_counter() - start:.0f} s",
              flush=True)
    before = [initial_log_det(config, run) for run in range(config.runs)]
    for method in config.methods:
        print(f"\n{method}: targets seen after {args.views} views, exact fitness reached, "
              "planning seconds")
        print(f"{'run':>4} {'default':>8} {'exact':>6} {'fit default':>12} {'fit exact':>12} "
              f"{'ratio':>6} {'s default':>9} {'s exact':>8}")
        rows = []
        for run in range(config.runs):
            fast, slow = (results[e][run].methods[method] for e in (False, True))
            fit = [reached_fitness(method, m.fitness, before[run]) for m in (fast, slow)]
            rows.append((fast.targets_seen[-1], slow.targets_seen[-1], *fit, fast.seconds,
                         slow.seconds))
            print(f"{run:>4} {rows[-1][0]:>8} {rows[-1][1]:>6} {fit[0]:>12.1f} {fit[1]:>12.1f} "
                  f"{fit[0] / fit[1]:>6.3f} {fast.seconds:>9.1f} {slow.seconds:>8.1f}")
        table = np.array(rows)
        mean = table.mean(axis=0)
        print(f"mean {mean[0]:>8.2f} {mean[1]:>6.2f} {mean[2]:>12.1f} {mean[3]:>12.1f} "
              f"{mean[2] / mean[3]:>6.3f} {mean[4]:>9.1f} {mean[5]:>8.1f}")
        print(f"targets: default - exact = {mean[0] - mean[1]:+.2f} (bar: >= -1); fitness "
              f"ratio {mean[2] / mean[3]:.3f} (bar: >= 0.98); median time ratio "
              f"{np.median(table[:, 5] / table[:, 4]):.1f}x")


if __name__ == "__main__":
    main()
