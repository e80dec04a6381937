"""Levers on the planner in the forest that goes on (issue 22, part 6), measured on study forests.

Three experiments on the forests of the default study (``simulate --runs 18 --seed 0``: run r
here is that study's forest r), each printing one JSON line per forest:

- ``levers VARIANT RUN...``: J_v and J_d planned on the reconstruction with one setting of the
  study changed (``firstsight``: alpha's threshold 0.5 and slope 3, a vertex one view saw is
  done; ``search4x``: population 100, 40 generations; ``pitch10``: pitch range -90 to -10
  degrees); targets detected at 1, 4 and 15 px after 0..20 views. Compare with the study's own
  rows for those forests (the defaults).
- ``band RUN``: the ceiling's references (:mod:`nbvplan.sim.ceiling`: 3000 safe poses of the
  true forest, the oracle, the informed reference) after 20 views, once from every pose and
  once only from the poses at or above the planned methods' band floor: what the band costs.
- ``bodies RUN``: a criterion that counts bodies, not vertices, on the planner's own model:
  3000 candidate poses drawn from the reconstruction's pose box as the search draws them,
  400 probe bodies (4 draws of 100, the study's shape) laid uniformly over the area's
  estimated ground, a greedy on the expected probes newly detected on the planning scene, its
  picks judged on the true forest.

Usage: python benchmarks/forest_levers.py levers firstsight 0 1 2
       python benchmarks/forest_levers.py band 0
       python benchmarks/forest_levers.py bodies 0

Cost (2 shared cores, one process per forest): levers 6-25 s per plan; band and bodies about
1300 s per forest.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np

import nbvplan.sim.study as study
from nbvplan.fitness import VisibilityWeights
from nbvplan.optimize import EvolutionConfig
from nbvplan.planner import default_bounds
from nbvplan.search_scoring import cameras_of
from nbvplan.sim.ceiling import (
    CeilingConfig,
    counts_after,
    greedy_picks,
    informed_knowledge,
    safe_poses,
)
from nbvplan.sim.forest import Posture, initial_nadir_cameras, lay_body
from nbvplan.sim.render import detect_targets

VIEWS = 20
STUDY = study.StudyConfig(runs=18, seed=0)
"""The default study whose forests these are (run r is its forest r)."""


def study_forest(run: int):
    """Forest ``run`` of the default study, its nadir grid and its search area."""
    forest = study.make_forest(STUDY, run)
    intrinsics = study.study_intrinsics(STUDY)
    initial = initial_nadir_cameras(forest, intrinsics, STUDY.nadir_altitude_m)
    return forest, intrinsics, initial, study.study_search_area(STUDY, forest.area_m)


def levers(variant: str, runs: list[int]) -> None:
    config = dataclasses.replace(STUDY, methods=("visibility", "geometry"),
                                 models=("reconstruction",), detect_extent_px=(1, 4, 15))
    planner_config = study.PlannerConfig
    if variant == "firstsight":
        # The study builds its PlannerConfig itself; this experiment swaps the weights in.
        study.PlannerConfig = lambda **kw: planner_config(
            **kw, weights=VisibilityWeights(threshold=0.5, slope=3.0))
    elif variant == "search4x":
        config = dataclasses.replace(config, evolution=EvolutionConfig(population=100,
                                                                       generations=40))
    elif variant == "pitch10":
        config = dataclasses.replace(config, pitch_range_deg=(-90.0, -10.0))
    else:
        raise SystemExit(f"unknown variant {variant!r}")
    for run in runs:
        start = time.perf_counter()
        result = study.run_once(config, run, n_threads=1)
        print(json.dumps({"variant": variant, "run": run,
                          "seconds": time.perf_counter() - start,
                          "methods": {name: {"1": list(m.targets_seen),
                                             "4": list(m.targets_detected[4]),
                                             "15": list(m.targets_detected[15]),
                                             "unflyable": len(m.unflyable_views),
                                             "seconds": m.seconds}
                                      for name, m in result.methods.items()}}), flush=True)


def band(run: int) -> None:
    forest, intrinsics, initial, area = study_forest(run)
    bounds = default_bounds(forest.scene, margin_m=STUDY.area_margin_m, search_area=area,
                            pitch_range_deg=STUDY.pitch_range_deg)
    start = time.perf_counter()
    rng = np.random.default_rng(12345 + run)
    ceiling = CeilingConfig()
    poses, _ = safe_poses(forest, bounds, ceiling.n_poses, intrinsics, rng, ceiling)
    xyz = np.array([c.position_m for c in poses])
    floor, _ = bounds.band_at_m(xyz[:, :2])
    in_band = xyz[:, 2] >= floor - 1e-6
    _, initial_extents = detect_targets(forest, initial, 1.0, with_extents=True)
    _, extents = detect_targets(forest, poses, 1.0, with_extents=True)
    # The informed reference's knowledge, at 1 px as the study's (1, 4) ceiling takes it.
    informed_detects, informed_before = informed_knowledge(forest, initial, poses, rng,
                                                           ceiling, 1.0, 1)
    already = initial_extents.max(axis=0, initial=0.0) >= 4
    detected = extents >= 4
    out = {"run": run, "poses_in_band": int(in_band.sum())}
    for name, mask in (("all", np.ones(len(poses), bool)), ("band", in_band)):
        rows = np.flatnonzero(mask)
        oracle = rows[greedy_picks(detected[rows], already, VIEWS)]
        informed = rows[greedy_picks(informed_detects[rows], informed_before, VIEWS)]
        out[name] = {"ceiling": int((already | detected[rows].any(axis=0)).sum()),
                     "oracle": counts_after(detected, already, list(oracle), VIEWS),
                     "informed": counts_after(detected, already, list(informed), VIEWS)}
        if name == "all":
            out["informed_picks_in_band"] = int(in_band[informed].sum())
    out["seconds"] = time.perf_counter() - start
    print(json.dumps(out), flush=True)


class _EstimatedGround:
    """The planner's ground model as something a body can be laid on."""

    def __init__(self, ground):
        self.ground = ground

    def height_m(self, xy):
        return self.ground.height_at(np.asarray(xy, dtype=np.float64).reshape(-1, 2))


def bodies(run: int, n_candidates: int = 3000, n_draws: int = 4, n_probes: int = 100) -> None:
    forest, intrinsics, initial, area = study_forest(run)
    start = time.perf_counter()
    scene, ground = study.planning_model_and_ground(forest, initial, "reconstruction")
    bounds = default_bounds(scene, ground=ground, margin_m=STUDY.area_margin_m,
                            search_area=area, pitch_range_deg=STUDY.pitch_range_deg)
    rng = np.random.default_rng(777 + run)
    candidates = cameras_of(bounds.repair(bounds.sample(n_candidates, rng)), intrinsics, bounds)
    laid_on = _EstimatedGround(ground)
    x0, y0, x1, y1 = forest.area_m
    postures = list(Posture)
    model = dataclasses.replace(forest, scene=scene, targets=())
    detects, before = [], []
    for draw in rng.spawn(n_draws):
        probes = []
        while len(probes) < n_probes:
            body = lay_body(len(probes), np.array([draw.uniform(x0, x1), draw.uniform(y0, y1)]),
                            draw.uniform(0.0, 360.0), postures[int(draw.integers(len(postures)))],
                            forest.config.target_size_m, laid_on)
            if np.isfinite(body.vertices_m).all():  # outside the ground model: no ground
                probes.append(body)
        world = dataclasses.replace(model, targets=tuple(probes))
        _, first = detect_targets(world, initial, 0.5, with_extents=True)
        _, seen = detect_targets(world, candidates, 0.5, with_extents=True)
        detects.append(seen >= 0.5)
        before.append(first.max(axis=0, initial=0.0) >= 0.5)
    detects, before = np.hstack(detects), np.concatenate(before)
    picks = greedy_picks(detects, before, VIEWS)
    seconds = time.perf_counter() - start
    _, initial_extents = detect_targets(forest, initial, 1.0, with_extents=True)
    _, extents = detect_targets(forest, [candidates[i] for i in picks], 1.0, with_extents=True)
    print(json.dumps({"run": run, "probes_seen_by_nadir": int(before.sum()),
                      "probes": int(before.size),
                      "probes_detected": counts_after(detects, before, picks, VIEWS),
                      "true_4px": counts_after(extents >= 4,
                                               initial_extents.max(axis=0, initial=0.0) >= 4,
                                               list(range(len(picks))), VIEWS),
                      "seconds": seconds}), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="experiment", required=True)
    lever = sub.add_parser("levers")
    lever.add_argument("variant", choices=("firstsight", "search4x", "pitch10"))
    lever.add_argument("runs", type=int, nargs="+")
    for name in ("band", "bodies"):
        sub.add_parser(name).add_argument("run", type=int)
    args = parser.parse_args()
    if args.experiment == "levers":
        levers(args.variant, args.runs)
    elif args.experiment == "band":
        band(args.run)
    else:
        bodies(args.run)


if __name__ == "__main__":
    main()
