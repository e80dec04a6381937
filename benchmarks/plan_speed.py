"""Wall time and plan quality of the default search against the exact one, case by case.

Both paths run on the same forest and seed, one after the other, each in a child process forked
from this one (so each reports its own peak resident memory and CPU time); the speed-up and the
exact fitness the default path's views reach, over the exact path's, are printed per case. The
exact path is the reference (``nbvplan plan --exact``).

Cases (20-view plans from the 36 nadir cameras, default pose box unless said):

- ``default``: the island forest (``--surround 0 --understory none``: the default forest the
  tables of docs/performance.md were measured on, 47k faces), terrain-following default band;
- ``below-canopy``: the island forest, a fixed band z in [5, 20] m, its low half below the
  canopy top (10.8 m on seed 0), as a user flying among the tree tops would set it;
- ``tall-trees``: the forest the issue that asked for this benchmark was tried on, one this
  project's defaults never saw: taller trees (trunks 10-16 m, crowns from 5-10 m up and 5-10 m
  deep, tops at up to 19 m; 64k-72k faces) and a fixed band z in [15, 40] m, its low part
  below the tallest tops;
- ``hills``: a forest with 30 m of relief (``--relief 30``), terrain-following default band;
- ``benchmark``: the 200k-face benchmark forest, terrain-following default band;
- ``forest``: today's default forest (the area inside 20 m of forest with an understory, some
  277k faces), planned over its search area (``plan --search-area``).

Usage: python benchmarks/plan_speed.py [--cases default,below-canopy,hills] [--seeds 0,1,2]
       [--views 20] [--fitness visibility] [--paths default,exact] [--threads 2]
       [--search-vertices 16384] [--table-grid G]   (default: the planner's choice)
       [--max-gsd CM]   (both paths plan under the resolution rule of ``plan --max-gsd``)
       [--search-seeds 1,101]   (a draw of the search per value: its seed is the forest's
                                 plus the value)
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import resource
import statistics
import time

import numpy as np
import shapely
from plan_quality import placed_log_det

from nbvplan.planner import PlannerConfig, default_bounds, plan_views
from nbvplan.planner_config import DEFAULT_SEARCH_VERTICES
from nbvplan.sim import (
    BENCHMARK_CONFIG,
    ForestConfig,
    default_intrinsics,
    generate_forest,
    initial_nadir_cameras,
)
from nbvplan.sim.forest_config import island

HILLS_RELIEF_M = 30.0
TALL_TREES = ForestConfig(trunk_height_m=(10.0, 16.0), crown_base_height_m=(5.0, 10.0),
                          crown_height_m=(5.0, 10.0))
CASES = {
    "default": (island(), None),
    "below-canopy": (island(), (5.0, 20.0)),
    "tall-trees": (island(TALL_TREES), (15.0, 40.0)),
    "hills": (island(ForestConfig(terrain_relief_m=HILLS_RELIEF_M)), None),
    "benchmark": (BENCHMARK_CONFIG, None),
    "forest": (ForestConfig(), None),
}
"""Case -> (forest, z range or None for the default band). The cases of docs/performance.md
are the island (the paper's world, as they were measured); ``forest`` is today's default
world, the search area inside 20 m of forest with an understory, planned as ``plan
--search-area`` plans it: the fitness counts the area's vertices only and the pose box is the
area grown by the margin."""


def one_plan(case: str, fitness: str, exact: bool, views: int, seed: int, threads: int,
             search_vertices: int, max_gsd_m: float | None, search_seed: int,
             table_grid: int | None, queue) -> None:
    config, z_range = CASES[case]
    forest = generate_forest(config, np.random.default_rng(seed))
    intrinsics = default_intrinsics()
    initial = initial_nadir_cameras(forest, intrinsics)
    usage = resource.getrusage(resource.RUSAGE_SELF)
    cpu_start = usage.ru_utime + usage.ru_stime
    start = time.perf_counter()
    area = shapely.box(*forest.area_m) if case == "forest" else None
    bounds = default_bounds(forest.scene, z_range_m=z_range, search_area=area)
    first = []
    plan = plan_views(forest.scene, initial, intrinsics, views, bounds,
                      np.random.default_rng(seed + search_seed),
                      PlannerConfig(fitness=fitness, exact=exact, n_threads=threads,
                                    search_vertices=search_vertices, max_gsd_m=max_gsd_m,
                                    table_grid=table_grid),
                      on_view=lambda view: first or first.append(time.perf_counter() - start),
                      search_area=area)
    wall = time.perf_counter() - start
    usage = resource.getrusage(resource.RUSAGE_SELF)
    cpu = usage.ru_utime + usage.ru_stime - cpu_start
    peak_mb = usage.ru_maxrss / 1024
    reached = (sum(v.fitness for v in plan.views) if fitness == "visibility"
               else plan.views[-1].fitness - placed_log_det(forest.scene, initial))
    queue.put((wall, first[0], cpu, peak_mb, reached, forest.scene.n_faces, plan.search))


def measure(*args):
    context = mp.get_context("fork")
    queue = context.Queue()
    process = context.Process(target=one_plan, args=(*args, queue))
    process.start()
    result = queue.get()
    process.join()
    return result


def summary_line(case: str, fitness: str, rows: dict, paths: list[str], seeds: list[int]
                 ) -> list:
    """[case, fitness, median wall of the first path] and, with two paths, the second's
    median wall, the speed-up, the mean J ratio and the ratios per seed."""
    def median_wall(path: str) -> float:
        return statistics.median(r[0] for seed in seeds for r in rows[path][seed])

    def mean_j(path: str, seed: int) -> float:
        return float(np.mean([r[2] for r in rows[path][seed]]))

    line = [case, fitness, median_wall(paths[0])]
    if len(paths) == 2:
        exact_wall = median_wall(paths[1])
        ratios = [mean_j(paths[0], seed) / mean_j(paths[1], seed) for seed in seeds]
        line += [exact_wall, exact_wall / line[2], float(np.mean(ratios)),
                 " ".join(f"{r:.3f}" for r in ratios)]
    return line


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default="default,below-canopy,hills")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--views", type=int, default=20)
    parser.add_argument("--fitness", default="visibility")
    parser.add_argument("--paths", default="default,exact")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--search-vertices", type=int, default=DEFAULT_SEARCH_VERTICES,
                        help="The default path's sample (0: every vertex of the region).")
    parser.add_argument("--table-grid", type=int, default=None, metavar="G",
                        help="The default path's depth-table bins per side (default: the "
                        "planner's choice for the pose box).")
    parser.add_argument("--max-gsd", type=float, default=None, metavar="CM")
    parser.add_argument("--search-seeds", "--search-seed", default="1",
                        help="Comma list: each forest is planned once per value, the search's "
                        "generator seeded with the forest's seed plus it (several values: "
                        "several draws of the same search, to measure its spread; the J ratio "
                        "then compares the draws' mean J of each path).")
    args = parser.parse_args()
    max_gsd_m = None if args.max_gsd is None else args.max_gsd / 100.0
    paths = args.paths.split(",")
    seeds = [int(s) for s in args.seeds.split(",")]
    draws = [int(s) for s in args.search_seeds.split(",")]
    rule = "" if max_gsd_m is None else f", --max-gsd {args.max_gsd:g}"
    print(f"{args.views}-view plans, {args.threads} threads{rule}; wall from the pose box to "
          "the last view (the depth table's rays included); 'J' is the exact fitness the views "
          "reached (J_v: sum of the views' gains; J_d: gain over the initial cameras)", flush=True)
    print(f"{'case':>12} {'fitness':>10} {'seed':>4} {'draw':>4} {'path':>6} {'faces':>7} "
          f"{'wall s':>7} "
          f"{'first s':>7} {'cpu s':>7} {'peak MB':>7} {'J':>10}", flush=True)
    summary = []
    for case in args.cases.split(","):
        for fitness in args.fitness.split(","):
            # rows[path][forest seed] = [(wall, first, J) per draw]
            rows: dict[str, dict] = {path: {seed: [] for seed in seeds} for path in paths}
            for seed in seeds:
                for draw in draws:
                    for path in paths:
                        wall, first, cpu, peak, reached, faces, search = measure(
                            case, fitness, path == "exact", args.views, seed, args.threads,
                            args.search_vertices, max_gsd_m, draw, args.table_grid)
                        rows[path][seed].append((wall, first, reached))
                        print(f"{case:>12} {fitness:>10} {seed:>4} {draw:>4} {search:>6} "
                              f"{faces:>7} {wall:>7.1f} {first:>7.2f} {cpu:>7.1f} {peak:>7.0f} "
                              f"{reached:>10.1f}", flush=True)

            summary.append(summary_line(case, fitness, rows, paths, seeds))
    print("\nmedian wall over the seeds and draws; J ratio: mean over the forest seeds of the "
          "default path's J over the exact path's (each the mean over the draws), then per seed")
    print(f"{'case':>12} {'fitness':>10} {'default s':>9} {'exact s':>8} {'speed-up':>8} "
          f"{'J ratio':>7}  per seed")
    for line in summary:
        if len(line) == 3:
            print(f"{line[0]:>12} {line[1]:>10} {line[2]:>9.1f}")
        else:
            print(f"{line[0]:>12} {line[1]:>10} {line[2]:>9.1f} {line[3]:>8.1f} "
                  f"{line[4]:>7.1f}x {line[5]:>7.3f}  {line[6]}")


if __name__ == "__main__":
    main()
