"""The study across forest kinds, planned on the truth and on the reconstruction.

So that the conclusions do not rest on one generator's settings: for each kind of forest
(density 450 to 850 trees/ha, broadleaf and conifer crowns, low and high crown bases, flat and
sloped ground) a small study with the same seed: J_v and ground J_v planned on the true
forest and on the reconstruction of its nadir photos (ground estimated, canopy read as a
slab), and the perimeter-ring, oblique-grid and random baselines. Prints one table of targets
detected (at ``--extent`` pixels along their longest visible extent: 4, the study's headline,
by default; 1 is the paper's "seen") after 0, 5, 10 and 20 views per kind and method (mean
over the kind's runs), and the mean over kinds. Each kind is the default world (the forest
going on beyond the area, with its understory); ``--island`` takes the paper's island instead.

Usage: python benchmarks/forest_kinds.py [--runs 3] [--views 20] [--jobs 2] [--seed 0]
       [--extent 4] [--island] [--out forest_kinds.md]
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from nbvplan.sim.forest_config import ForestConfig, forest_kind, island
from nbvplan.sim.study import StudyConfig, run_study, summarize

KINDS = {
    "mixed, 450/ha": dict(trees_per_hectare=450.0),
    "mixed, 850/ha": dict(trees_per_hectare=850.0),
    "broadleaf, low bases": dict(crowns="broadleaf", crown_base="low"),
    "broadleaf, high bases": dict(crowns="broadleaf", crown_base="high"),
    "broadleaf, sloped": dict(crowns="broadleaf", terrain_relief_m=2.0),
    "conifer, low bases": dict(crowns="conifer", crown_base="low"),
    "conifer, high bases": dict(crowns="conifer", crown_base="high"),
    "conifer, sloped": dict(crowns="conifer", terrain_relief_m=2.0),
}
"""Each kind: the crowns and crown bases of :func:`forest_kind`, then any ForestConfig field."""
METHODS = ("visibility", "ground-visibility", "perimeter-ring", "oblique-grid", "random")
CHECKPOINTS = (0, 5, 10, 20)


def kind_config(spec: dict, world: ForestConfig) -> ForestConfig:
    spec = dict(spec)
    base = forest_kind(world, spec.pop("crowns", "mixed"), spec.pop("crown_base", "default"))
    return dataclasses.replace(base, **spec)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--views", type=int, default=20)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--extent", type=int, default=4,
                        help="pixels along a target's longest visible extent that detect it")
    parser.add_argument("--island", action="store_true",
                        help="the paper's island (no surround, no understory)")
    parser.add_argument("--out", type=Path, default=None, help="also write the table here")
    args = parser.parse_args()
    checkpoints = [v for v in CHECKPOINTS if v <= args.views]
    world = island(ForestConfig()) if args.island else ForestConfig()
    rows, per_method = [], {}
    start = time.perf_counter()
    for name, spec in KINDS.items():
        config = StudyConfig(runs=args.runs, views=args.views, methods=METHODS,
                             models=("truth", "reconstruction"), forest=kind_config(spec, world),
                             detect_extent_px=tuple(sorted({1, args.extent})), seed=args.seed)
        kind_start = time.perf_counter()
        table = summarize(run_study(config, jobs=args.jobs), checkpoints, args.extent)
        print(f"{name}: {time.perf_counter() - kind_start:.0f} s", flush=True)
        for method, values in table.items():
            means = [values[v][0] for v in checkpoints]
            rows.append((name, method, means))
            per_method.setdefault(method, []).append(means)
    header = "| forest | method | " + " | ".join(f"N = {v}" for v in checkpoints) + " |"
    lines = [f"Targets detected (of 100) at {args.extent} px after the 36 nadir views plus N "
             f"added views, mean over {args.runs} forests per kind "
             f"({'the island' if args.island else 'the default world'}, study seed {args.seed}); "
             f"{time.perf_counter() - start:.0f} s in all.", "", header,
             "|---|---|" + "---|" * len(checkpoints)]
    lines += [f"| {name} | {method} | " + " | ".join(f"{m:.1f}" for m in means) + " |"
              for name, method, means in rows]
    lines += ["", "Mean over the kinds:", "", "| method | " + " | ".join(
        f"N = {v}" for v in checkpoints) + " |", "|---|" + "---|" * len(checkpoints)]
    lines += [f"| {method} | " + " | ".join(f"{m:.1f}" for m in np.mean(means, axis=0)) + " |"
              for method, means in per_method.items()]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out is not None:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
