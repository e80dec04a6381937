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
- ``porous RUN``: J_v's greedy (soft sightings) over 3000 candidate poses on the
  reconstruction's ground, its canopy read as the opaque slab, as porous
  (:mod:`nbvplan.porous_canopy`: one extinction, or one per cell from the nadir photos' gap
  fraction) and with the optics of an understory no photo shows; each reading's picks judged
  on the true forest at 4 px, beside the study's own J_v and the ring on that forest.
- ``porous_search RUN``: the opaque slab and the gap-fraction canopy of ``porous`` read by
  the evolutionary search itself (the study's settings, the same seed for both), 20 views on
  the area's ground; the views judged on the truth at 4 px.
- ``criterion RESULTS RUN...``: search or criterion? The exact J_v, on the reconstruction, of
  the views each method of a default study's ``results.json`` flew, in their order, beside
  their detections at 4 px: the planned views score more J_v than the ring's; if they detect
  no more, the criterion is the limit, not the search.

Usage: python benchmarks/forest_levers.py levers firstsight 0 1 2
       python benchmarks/forest_levers.py band 0
       python benchmarks/forest_levers.py bodies 0
       python benchmarks/forest_levers.py porous 0 [--kind "mixed, 450/ha"]
       python benchmarks/forest_levers.py porous_search 0 [--kind "conifer, high bases"]
       python benchmarks/forest_levers.py criterion study/results.json 0 1 2

Cost (2 shared cores, one process per forest): levers 6-25 s per plan; band and bodies about
1300 s per forest; porous about 70 s per forest;
porous_search about 250 s per forest.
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


def study_forest(run: int, config: study.StudyConfig = STUDY):
    """Forest ``run`` of the default study (or of ``config``), its nadir grid and its search
    area."""
    forest = study.make_forest(config, run)
    intrinsics = study.study_intrinsics(config)
    initial = initial_nadir_cameras(forest, intrinsics, config.nadir_altitude_m)
    return forest, intrinsics, initial, study.study_search_area(config, forest.area_m)


def levers_config(variant: str) -> study.StudyConfig:
    """The study of ``levers VARIANT``: J_v and J_d on the reconstruction, with the variant's
    setting changed in the planner template or the pose box."""
    config = dataclasses.replace(STUDY, methods=("visibility", "geometry"),
                                 models=("reconstruction",), detect_extent_px=(1, 4, 15))
    if variant == "firstsight":
        return dataclasses.replace(config, planner=dataclasses.replace(
            config.planner, weights=VisibilityWeights(threshold=0.5, slope=3.0)))
    if variant == "search4x":
        return dataclasses.replace(config, planner=dataclasses.replace(
            config.planner, evolution=EvolutionConfig(population=100, generations=40)))
    if variant == "pitch10":
        return dataclasses.replace(config, pose_box=dataclasses.replace(
            config.pose_box, pitch_range_deg=(-90.0, -10.0)))
    raise SystemExit(f"unknown variant {variant!r}")


def levers(variant: str, runs: list[int]) -> None:
    config = levers_config(variant)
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
    bounds = STUDY.pose_box.bounds(forest.scene, search_area=area)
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
    bounds = STUDY.pose_box.bounds(scene, ground, area)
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


def _visibility_rows(cameras, points, see) -> np.ndarray:
    """(C, P) float32: ``see(centre, points_in_image)`` (a 0..1 chance each) per camera."""
    rows = np.zeros((len(cameras), len(points)), dtype=np.float32)
    for c, camera in enumerate(cameras):
        mask = camera.in_image(points)
        if mask.any():
            rows[c, mask] = see(camera.center_w, points[mask])
    return rows


def _soft_greedy(rows: np.ndarray, before: np.ndarray, views: int) -> list[int]:
    """J_v's greedy with soft sightings: each pick maximises sum_i alpha(m_i) v_ci over the
    region, then m_i += v_ci (expected view counts)."""
    weights = VisibilityWeights()
    counts = before.astype(np.float64).copy()
    picks: list[int] = []
    for _ in range(views):
        gains = rows @ weights.alpha(counts).astype(np.float32)
        gains[picks] = -1.0
        pick = int(np.argmax(gains))
        picks.append(pick)
        counts += rows[pick]
    return picks


SHRUB_COVER = 0.25
"""The understory's cover the optics assume: the middle of the 10-40 % shrub-layer cover of
temperate forests (the same source our generator's default cites)."""
STEM_DIAMETER_M = 0.3


def _stems_per_m2(canopy) -> float:
    """Stems per square metre read from the canopy height model: treetops as its local maxima
    within 1.5 m (individual tree detection by a fixed window)."""
    from nbvplan.ground import max_filter

    chm = np.nan_to_num(canopy.top_m - canopy.ground_m, nan=0.0)
    tops = (chm >= 1.5) & (chm >= max_filter(chm, 3))
    known = np.isfinite(canopy.ground_m)
    return float(tops.sum()) / (known.sum() * canopy.cell_m ** 2)


def _understory_optics(canopy, stems_per_m2: float):
    """The transmission of what no nadir photo shows, between the ground and the crowns: an
    understory layer of cover ``SHRUB_COVER`` (a turbid layer: (1 - cover)^(1 / sin e) at
    elevation e) and trunks of ``STEM_DIAMETER_M`` at the stem density read from the crowns
    (a Poisson forest: exp(-n d L) over the horizontal run L below the crown base)."""
    depth_per_rise = -np.log1p(-SHRUB_COVER)

    def transmission(origin, targets):
        origin = np.broadcast_to(origin, targets.shape)
        d = origin - targets
        horizontal = np.hypot(d[:, 0], d[:, 1])
        rise = np.maximum(d[:, 2], 1e-6)
        sin_e = rise / np.hypot(horizontal, rise)
        i = np.clip(np.rint((targets[:, 0] - canopy.origin_m[0]) / canopy.cell_m).astype(int),
                    0, canopy.top_m.shape[1] - 1)
        j = np.clip(np.rint((targets[:, 1] - canopy.origin_m[1]) / canopy.cell_m).astype(int),
                    0, canopy.top_m.shape[0] - 1)
        crown_base = np.nan_to_num(canopy.base_m[j, i] - canopy.ground_m[j, i], nan=0.0)
        # The run below the crown base: all of it where the view stands lower (min <= 1).
        run = np.minimum(crown_base, rise) * horizontal / rise
        return np.exp(-depth_per_rise / sin_e - stems_per_m2 * STEM_DIAMETER_M * run)

    return transmission


@dataclasses.dataclass
class _CanopySetting:
    """One forest's planning inputs on its reconstruction and the readings of its canopy."""

    config: study.StudyConfig
    forest: object
    intrinsics: object
    initial: list
    bounds: object
    points: np.ndarray
    """(P, 3) the reconstruction's ground vertices in the search area."""
    readings: dict
    """name -> see(origin (3,), targets (M, 3)) -> (M,) chances in [0, 1]."""
    stems: float
    gap: np.ndarray
    one_k: object


def _canopy_readings(run: int, kind: str | None) -> _CanopySetting:
    """Forest ``run`` (of ``kind``), its reconstruction's pose box and ground, and each
    reading of its canopy (see :func:`porous`)."""
    import shapely
    from forest_kinds import KINDS, kind_config

    from nbvplan.ground import estimate_ground
    from nbvplan.planning_scene import CanopyModel, planning_scene
    from nbvplan.porous_canopy import extinction_from_gap_fraction, porous_canopy
    from nbvplan.scene import Scene
    from nbvplan.sim.reconstruction import nadir_gap_fraction, reconstruct

    config = STUDY if kind is None else dataclasses.replace(
        STUDY, forest=kind_config(KINDS[kind], STUDY.forest))
    forest, intrinsics, initial, area = study_forest(run, config)
    recon = reconstruct(forest.scene, initial)
    mesh = Scene.from_arrays(recon.vertices_m, recon.faces)
    ground = estimate_ground(recon.vertices_m, recon.faces)
    slab = planning_scene(mesh, ground, CanopyModel()).scene
    bounds = STUDY.pose_box.bounds(slab, ground, area)
    points = ground.mesh()[0]
    points = points[shapely.intersects_xy(area, points[:, 0], points[:, 1])]
    one_k = porous_canopy(mesh, ground)
    gap = nadir_gap_fraction(forest.scene, initial, ground)
    per_cell = porous_canopy(mesh, ground, extinction_per_m=extinction_from_gap_fraction(
        gap, one_k.thickness_m()))
    stems = _stems_per_m2(one_k)
    under = _understory_optics(one_k, stems)
    readings = {
        "opaque": lambda o, t: ~slab.segments_occluded(o, t),
        "opaque_under": lambda o, t: ~slab.segments_occluded(o, t) * under(o, t),
        "gap_under": lambda o, t: per_cell.transmission(o, t) * under(o, t),
        "porous_k2": one_k.transmission,
        "porous_k05": porous_canopy(mesh, ground, extinction_per_m=0.5).transmission,
        "porous_gap": per_cell.transmission,
    }
    return _CanopySetting(config, forest, intrinsics, initial, bounds, points, readings, stems,
                          gap, one_k)


def porous_search(run: int, kind: str | None = None) -> None:
    """The opaque slab and the gap-fraction canopy read by the evolutionary search itself (the
    study's search settings, the same seed for both), not by a greedy over fixed poses: each
    view maximises the soft J_v over the area's ground vertices; the views judged on the
    truth at 4 px."""
    from nbvplan.optimize import evolve

    start = time.perf_counter()
    setting = _canopy_readings(run, kind)
    weights = VisibilityWeights()
    _, initial_extents = detect_targets(setting.forest, setting.initial, 1.0, with_extents=True)
    already = initial_extents.max(axis=0, initial=0.0) >= 4
    out = {"run": run, "kind": kind}
    for name in ("opaque", "porous_gap"):
        t0 = time.perf_counter()
        see = setting.readings[name]
        counts = _visibility_rows(setting.initial, setting.points, see).sum(axis=0)
        counts = counts.astype(np.float64)
        rng = np.random.default_rng(4242 + run)
        placed = []
        for _ in range(VIEWS):
            alpha = weights.alpha(counts).astype(np.float32)

            def objective(genes, alpha=alpha, see=see):
                cameras = cameras_of(genes, setting.intrinsics, setting.bounds)
                return _visibility_rows(cameras, setting.points, see) @ alpha

            result = evolve(objective, setting.bounds, setting.config.planner.evolution, rng)
            camera = cameras_of(np.array([result.genes]), setting.intrinsics, setting.bounds)[0]
            placed.append(camera)
            counts += _visibility_rows([camera], setting.points, see)[0]
        _, extents = detect_targets(setting.forest, placed, 1.0, with_extents=True)
        out[name] = {"true_4px": counts_after(extents >= 4, already, list(range(VIEWS)), VIEWS),
                     "seconds": time.perf_counter() - t0}
    out["seconds"] = time.perf_counter() - start
    print(json.dumps(out), flush=True)


def porous(run: int, kind: str | None = None, n_candidates: int = 3000) -> None:
    """J_v's greedy over fixed candidates on the reconstruction's ground, the canopy read three
    ways: the opaque slab (the planner's model), porous with one extinction, porous with the
    extinction per cell from the nadir photos' gap fraction; the picks judged on the truth.
    Beside them, the study's own J_v (the search, all vertices) and the ring on this forest.
    ``kind``: a forest kind of benchmarks/forest_kinds.py in place of the default forest."""
    start = time.perf_counter()
    setting = _canopy_readings(run, kind)
    config, forest, intrinsics, initial = (setting.config, setting.forest, setting.intrinsics,
                                           setting.initial)
    points, readings, gap, one_k = setting.points, setting.readings, setting.gap, setting.one_k
    stems = setting.stems
    rng = np.random.default_rng(777 + run)
    candidates = cameras_of(setting.bounds.repair(setting.bounds.sample(n_candidates, rng)),
                            intrinsics, setting.bounds)
    _, initial_extents = detect_targets(forest, initial, 1.0, with_extents=True)
    already = initial_extents.max(axis=0, initial=0.0) >= 4
    out = {"run": run, "kind": kind, "points": len(points), "candidates": len(candidates),
           "stems_per_ha": stems * 1e4,
           "gap_fraction_median": float(np.nanmedian(gap[one_k.thickness_m() > 0])),
           "gap_fraction_mean": float(np.nanmean(gap[one_k.thickness_m() > 0]))}
    for name, see in readings.items():
        t0 = time.perf_counter()
        rows = _visibility_rows(candidates, points, see)
        before = _visibility_rows(initial, points, see).sum(axis=0)
        picks = _soft_greedy(rows, before, VIEWS)
        _, extents = detect_targets(forest, [candidates[i] for i in picks], 1.0,
                                    with_extents=True)
        out[name] = {"true_4px": counts_after(extents >= 4, already, list(range(VIEWS)), VIEWS),
                     "ground_seen_before": float(np.minimum(before, 1).mean()),
                     "seconds": time.perf_counter() - t0}
    config = dataclasses.replace(config, methods=("visibility", "perimeter-ring"),
                                 models=("reconstruction",), detect_extent_px=(4,))
    result = study.run_once(config, run, n_threads=1)
    for name, method in result.methods.items():
        out[name] = {"true_4px": list(method.targets_detected[4])}
    out["seconds"] = time.perf_counter() - start
    print(json.dumps(out), flush=True)


CRITERION_METHODS = ("visibility on reconstruction", "geometry on reconstruction",
                     "perimeter-ring", "oblique-grid")


def criterion(results_path: str, runs: list[int]) -> None:
    from nbvplan.camera import Camera
    from nbvplan.greedy_state import GreedyState

    with open(results_path) as file:
        results = json.load(file)
    for run in runs:
        forest, intrinsics, initial, area = study_forest(run)
        scene, _ = study.planning_model_and_ground(forest, initial, "reconstruction")
        flown = results["runs"][run]["methods"]
        out = {"run": run}
        for name in CRITERION_METHODS:
            state = GreedyState(scene, initial, STUDY.method_planner("visibility"), "all",
                                search_area=area)
            gains = []
            for step, record in enumerate(flown[name]["cameras"], start=1):
                camera = Camera(record["position_m"], record["pitch_deg"], record["yaw_deg"],
                                intrinsics)
                seen = state.visibility.visible(camera)
                gains.append(state.fitness(camera, seen))
                state.place(step, camera, seen, gains[-1])
            detected = flown[name]["targets_detected"]["4"]
            out[name] = {"jv_after": [float(np.sum(gains[:n])) for n in (5, 10, 20)],
                         "detected_4px_after": [detected[n] for n in (5, 10, 20)]}
        print(json.dumps(out), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="experiment", required=True)
    lever = sub.add_parser("levers")
    lever.add_argument("variant", choices=("firstsight", "search4x", "pitch10"))
    lever.add_argument("runs", type=int, nargs="+")
    for name in ("band", "bodies", "porous", "porous_search"):
        sub.add_parser(name).add_argument("run", type=int)
    for name in ("porous", "porous_search"):
        sub.choices[name].add_argument("--kind", default=None,
                                       help="a forest kind of benchmarks/forest_kinds.py")
    crit = sub.add_parser("criterion")
    crit.add_argument("results")
    crit.add_argument("runs", type=int, nargs="+")
    args = parser.parse_args()
    if args.experiment == "levers":
        levers(args.variant, args.runs)
    elif args.experiment == "band":
        band(args.run)
    elif args.experiment == "criterion":
        criterion(args.results, args.runs)
    elif args.experiment == "porous":
        porous(args.run, args.kind)
    elif args.experiment == "porous_search":
        porous_search(args.run, args.kind)
    else:
        bodies(args.run)


if __name__ == "__main__":
    main()
