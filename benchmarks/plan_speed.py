"""Wall time and peak memory of a plan: the default (sampled) search against the exact one.

Both paths run on the same forest, one after the other in child processes forked from this one
(so each reports its own peak resident memory), and the ratio is printed. The exact path is the
reference (``nbvplan plan --exact``).

Usage: python benchmarks/plan_speed.py [--forest default|benchmark|both] [--views 20]
       [--fitness visibility,geometry] [--seed 0]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import resource
import time

import numpy as np
from plan_quality import placed_log_det

from nbvplan.planner import PlannerConfig, default_bounds, plan_views
from nbvplan.sim import (
    BENCHMARK_CONFIG,
    ForestConfig,
    default_intrinsics,
    generate_forest,
    initial_nadir_cameras,
)


def one_plan(forest_name: str, fitness: str, exact: bool, views: int, seed: int, queue) -> None:
    config = BENCHMARK_CONFIG if forest_name == "benchmark" else ForestConfig()
    forest = generate_forest(config, np.random.default_rng(seed))
    intrinsics = default_intrinsics()
    initial = initial_nadir_cameras(forest, intrinsics)
    bounds = default_bounds(forest.scene, area_m=forest.area_m)
    start = time.perf_counter()
    plan = plan_views(forest.scene, initial, intrinsics, views, bounds,
                      np.random.default_rng(seed + 1),
                      PlannerConfig(fitness=fitness, exact=exact))
    wall = time.perf_counter() - start
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    newly = sum(v.n_newly_seen for v in plan.views)
    reached = (sum(v.fitness for v in plan.views) if fitness == "visibility"
               else plan.views[-1].fitness - placed_log_det(forest.scene, initial))
    queue.put((wall, peak_mb, reached, newly, forest.scene.n_faces, plan.search))


def measure(*args):
    queue = mp.get_context("fork").Queue()
    process = mp.get_context("fork").Process(target=one_plan, args=(*args, queue))
    process.start()
    result = queue.get()
    process.join()
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--forest", choices=["default", "benchmark", "both"], default="both")
    parser.add_argument("--views", type=int, default=20)
    parser.add_argument("--fitness", default="visibility,geometry")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    forests = ["default", "benchmark"] if args.forest == "both" else [args.forest]
    print(f"{args.views}-view plans; wall time includes building the sky table; 'J' is the "
          "exact fitness the views reached (J_v: sum of the views' gains; J_d: gain over the "
          "initial cameras)")
    print(f"{'forest':>9} {'fitness':>10} {'path':>9} {'faces':>7} {'wall s':>8} "
          f"{'peak MB':>8} {'J':>12} {'new verts':>9}")
    for forest in forests:
        for fitness in args.fitness.split(","):
            rows = {}
            for exact in (False, True):
                wall, peak, reached, newly, faces, search = measure(forest, fitness, exact,
                                                                    args.views, args.seed)
                rows[exact] = (wall, reached)
                print(f"{forest:>9} {fitness:>10} {search:>9} {faces:>7} {wall:>8.1f} "
                      f"{peak:>8.0f} {reached:>12.1f} {newly:>9}", flush=True)
            print(f"{'':>9} {'':>10} speed-up of the default path: "
                  f"{rows[True][0] / rows[False][0]:.1f}x; its J / the exact path's J: "
                  f"{rows[False][1] / rows[True][1]:.3f}", flush=True)


if __name__ == "__main__":
    main()
