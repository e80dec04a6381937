"""A study's results as ``results.json`` (every number) and ``summary.md`` (the table).

results.json's ``config`` keeps the keys and units of the studies before the options tree
(``StudyConfig.planner`` and ``StudyConfig.pose_box``): the planner's settings flat
(``exact``, ``evolution``, the resolution rule as ``max_gsd_cm``, centimetres per pixel,
``robust_copies`` and the prior's ``prior_discount`` and ``p_view`` where they apply), the
pose box's as ``area_margin_m``, ``pitch_range_deg`` and ``column_clearance_m``; any other
field of either that differs from its default under ``planner`` or ``pose_box``. This module
converts both ways (:data:`PLANNER_KEYS`, :data:`POSE_BOX_KEYS`), so that the files of older
studies read back, resume and report as they did.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, fields, is_dataclass, replace
from pathlib import Path

import numpy as np

from nbvplan.camera import Camera
from nbvplan.errors import InputError
from nbvplan.fitness import PriorDiscount
from nbvplan.io.atomic import write_text_atomic
from nbvplan.optimize import EvolutionConfig
from nbvplan.planner_config import PlannerConfig
from nbvplan.pose_box import PoseBoxOptions
from nbvplan.sim.ceiling import CeilingResult
from nbvplan.sim.forest_config import ISLAND_FIELDS
from nbvplan.sim.study import (
    FLIGHT_SAFETY,
    PLANNED_METHODS,
    STUDY_SET_FIELDS,
    MethodResult,
    RunResult,
    StudyConfig,
    headline_extent_px,
    method_of,
    result_name,
    study_intrinsics,
    summarize,
)

SUMMARY_VIEWS = (0, 5, 10, 20)
BEFORE_FLYABLE_CHECK = {"flyable_only": False}
"""What a results.json without the field was computed with: every view counted (the studies
before the check); a study with the check records it."""
PLANNER_KEYS = ("exact", "max_gsd_cm", "robust_copies", "prior_discount", "p_view",
                "evolution")
"""The keys of results.json's ``config`` that hold the planner template's settings
(:func:`_config_json` writes them, :func:`_planner_of_json` reads them back)."""
POSE_BOX_KEYS = {"area_margin_m": "margin_m", "pitch_range_deg": "pitch_range_deg",
                 "column_clearance_m": "column_clearance_m"}
"""The keys of results.json's ``config`` that hold pose-box settings -> their fields of
:class:`~nbvplan.pose_box.PoseBoxOptions`."""
_OWN_KEYS = frozenset({*STUDY_SET_FIELDS, "exact", "max_gsd_m", "robust_copies",
                       "prior_discount", "evolution"})
"""The planner fields results.json holds under their own keys, or that the study sets (not
recorded): the rest go under ``planner`` where they differ from their defaults."""


def summary_views(n_views: int) -> list[int]:
    """The view counts a summary reports: 0, 5, 10, 20 where they exist, and the last."""
    return sorted({v for v in SUMMARY_VIEWS if v <= n_views} | {n_views})


def _camera_json(camera: Camera) -> dict:
    return {"name": camera.name, "position_m": list(camera.position_m),
            "pitch_deg": camera.pitch_deg, "yaw_deg": camera.yaw_deg}


def _non_defaults(options, skip) -> dict:
    """The fields of the dataclass ``options`` (not named in ``skip``) that differ from their
    defaults, as plain JSON types."""
    default, values = type(options)(), asdict(options)
    return {f.name: values[f.name] for f in fields(options)
            if f.name not in skip and getattr(options, f.name) != getattr(default, f.name)}


def _rebuilt(cls, mapping: dict):
    """The dataclass ``cls`` of a mapping :func:`_non_defaults` wrote (its nested dataclasses
    and tuples rebuilt)."""
    default = cls()
    values = {}
    for name, value in mapping.items():
        kind = getattr(default, name)
        values[name] = (type(kind)(**value) if is_dataclass(kind) else
                        tuple(value) if isinstance(value, list) else value)
    return cls(**values)


def _config_json(config: StudyConfig) -> dict:
    planner, box = config.planner, config.pose_box
    discount = planner.prior_discount
    # The prior and the robust options only where set: results.json of studies without them
    # stay as they were, and resume.
    prior = ({} if config.prior_rings_m is None
             else {"prior_rings_m": list(config.prior_rings_m),
                   "prior_discount": discount.kind, "p_view": discount.p_view})
    robust = {} if config.robust is None else {"robust": list(config.robust),
                                               "robust_copies": planner.robust_copies}
    # Any other setting of the planner or the pose box only where it is not the default:
    # every study before the options tree had the defaults, and its file stays as it was.
    others = {key: value for key, value in (
        ("planner", _non_defaults(planner, _OWN_KEYS)),
        ("pose_box", _non_defaults(box, {*POSE_BOX_KEYS.values()}))) if value}
    # Through JSON once, so that it compares equal to what a reader gets back.
    return json.loads(json.dumps({**prior, **robust,
        "runs": config.runs, "views": config.views, "methods": list(config.methods),
        "models": list(config.models), "reconstruction_canopy": config.reconstruction_canopy,
        "detect_extent_px": list(config.detect_extent_px), "camera": config.camera,
        "pose_noise": None if config.pose_noise is None else list(config.pose_noise),
        "seed": config.seed, "nadir_altitude_m": config.nadir_altitude_m,
        "pitch_range_deg": list(box.pitch_range_deg), "area_margin_m": box.margin_m,
        "resolution_scale": config.resolution_scale, "exact": planner.exact,
        # The resolution rule only when on: results of studies without it still resume. In
        # centimetres per pixel, as the studies before the options tree wrote it (to 1e-9 cm:
        # the metres' float gives back the centimetres given).
        **({} if planner.max_gsd_m is None
           else {"max_gsd_cm": round(100.0 * planner.max_gsd_m, 9)}),
        # Likewise the columns down canopy gaps.
        **({} if box.column_clearance_m is None
           else {"column_clearance_m": box.column_clearance_m}),
        # The search area where one is given; its ROI rule always, so that a study planned
        # before the planned methods kept to the area is not continued by ones that do.
        **({} if config.search_area is None else {"search_area": config.search_area}),
        "search_area_roi": config.search_area_roi,
        # The ceiling where asked for; the check of flyable views where on, so that studies
        # before it (every view counted) keep their record and are not continued with it.
        **({} if config.ceiling_poses is None else {"ceiling_poses": config.ceiling_poses}),
        **({"flyable_only": True} if config.flyable_only else {}),
        # The surround and the understory only where the forest has them: results.json of
        # island studies (every study before them) stay as they were, and resume.
        "forest": {key: value for key, value in asdict(config.forest).items()
                   if key not in ISLAND_FIELDS or value != ISLAND_FIELDS[key]},
        "evolution": asdict(planner.evolution), **others}))


def _planner_of_json(config: dict) -> PlannerConfig:
    """The planner template of a results.json's ``config`` (:func:`_config_json`'s keys; a
    file without a key had its default)."""
    default = PlannerConfig()
    cm = config.get("max_gsd_cm")
    discount = PriorDiscount(config.get("prior_discount", default.prior_discount.kind),
                             config.get("p_view", default.prior_discount.p_view))
    return replace(
        _rebuilt(PlannerConfig, config.get("planner", {})),
        exact=config.get("exact", default.exact), max_gsd_m=None if cm is None else cm / 100.0,
        robust_copies=config.get("robust_copies", default.robust_copies),
        prior_discount=discount, evolution=EvolutionConfig(**config["evolution"]))


def _pose_box_of_json(config: dict) -> PoseBoxOptions:
    """The pose box of a results.json's ``config`` (:data:`POSE_BOX_KEYS` and ``pose_box``)."""
    recorded = {field: config[key] for key, field in POSE_BOX_KEYS.items() if key in config}
    return _rebuilt(PoseBoxOptions, {**config.get("pose_box", {}), **recorded})


def study_json(config: StudyConfig, results: Sequence[RunResult], wall_s: float | None = None
               ) -> dict:
    """Everything a study measured, as plain JSON types."""
    return {
        "config": _config_json(config),
        "complete": len(results) == config.runs,
        "wall_s": wall_s,
        "runs": [{
            "run": r.run, "n_faces": r.n_faces, "n_targets": r.n_targets, "seconds": r.seconds,
            "initial_cameras": [_camera_json(c) for c in r.initial],
            "initial_pixels": [list(row) for row in r.initial_pixels],
            "initial_extents": [list(row) for row in r.initial_extents],
            "methods": {name: {
                "targets_seen": list(m.targets_seen), "target_pixels": list(m.target_pixels),
                "fitness": list(m.fitness), "seconds": m.seconds,
                "histories": [[list(g) for g in h] for h in m.histories],
                "cameras": [_camera_json(c) for c in m.cameras],
                "pixels_per_camera": [list(row) for row in m.pixels_per_camera],
                "extents_per_camera": [list(row) for row in m.extents_per_camera],
                "targets_detected": {str(e): list(v) for e, v in m.targets_detected.items()},
                "targets_seen_flown": list(m.targets_seen_flown),
                "unflyable_views": list(m.unflyable_views),
            } for name, m in r.methods.items()},
            **({} if r.ceiling is None else {"ceiling": _ceiling_json(r.ceiling)}),
        } for r in results],
        "summary": {method: {str(v): {"mean": mean, "min": lo, "max": hi}
                             for v, (mean, lo, hi) in table.items()}
                    for method, table in summarize(results, summary_views(config.views)
                                                   ).items()},
    }


def _ceiling_json(ceiling: CeilingResult) -> dict:
    return {"n_poses": ceiling.n_poses, "n_drawn": ceiling.n_drawn,
            "ceiling": {str(e): v for e, v in ceiling.ceiling.items()},
            "oracle": {str(e): list(v) for e, v in ceiling.oracle.items()},
            "informed": {str(e): list(v) for e, v in ceiling.informed.items()},
            "seconds": ceiling.seconds}


def _ceiling_from_json(entry: dict) -> CeilingResult:
    def per_extent(mapping: dict) -> dict[int, tuple[int, ...]]:
        return {int(e): tuple(int(v) for v in counts) for e, counts in mapping.items()}

    return CeilingResult(n_poses=int(entry["n_poses"]), n_drawn=int(entry["n_drawn"]),
                         ceiling={int(e): int(v) for e, v in entry["ceiling"].items()},
                         oracle=per_extent(entry["oracle"]),
                         informed=per_extent(entry["informed"]),
                         seconds=float(entry["seconds"]))


def write_results_json(path: str | Path, config: StudyConfig, results: Sequence[RunResult],
                       wall_s: float | None = None) -> None:
    write_text_atomic(path, json.dumps(study_json(config, results, wall_s), indent=1))


def read_results_json(path: str | Path, config: StudyConfig) -> list[RunResult]:
    """The finished runs of a ``results.json`` written by :func:`write_results_json` for this
    very ``config`` (what ``simulate --resume`` goes on from).

    Raises
    ------
    InputError
        Naming the file: missing, malformed, or written for another configuration.
    """
    source = str(path)
    try:
        payload = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(source, "resume", "no results.json in this folder; run without "
                         "`resume` to start") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(source, "", f"cannot read the study's results ({exc})") from None
    if not isinstance(payload, dict) or payload.get("config") != _config_json(config):
        raise InputError(source, "config", "written by a study with other options; resume "
                         "with the same ones, or run without `resume` to start over")
    intrinsics = study_intrinsics(config)
    try:
        return [_run_from_json(entry, intrinsics) for entry in payload["runs"]]
    except (KeyError, TypeError, ValueError, InputError) as exc:
        raise InputError(source, "runs", f"malformed ({exc})") from None


def read_study_config(path: str | Path) -> StudyConfig:
    """The :class:`~nbvplan.sim.study.StudyConfig` a ``results.json`` was written with (the
    inverse of the ``config`` entry that :func:`nbvplan.io.study_file.study_json` writes).

    Raises
    ------
    InputError
        Naming the file and ``config``: unreadable, or a configuration this version cannot build.
    """
    from nbvplan.sim.forest import ForestConfig

    source = str(path)
    try:
        payload = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(source, "", f"cannot read the study's results ({exc})") from None
    config = payload.get("config") if isinstance(payload, dict) else None
    if not isinstance(config, dict):
        raise InputError(source, "config", "missing; not a results.json of nbvplan simulate")

    def tuples(mapping: dict) -> dict:
        # JSON has lists where the configuration has tuples (ranges, sizes, methods).
        return {k: tuple(v) if isinstance(v, list) else v for k, v in mapping.items()}

    try:
        nested = {"forest", "planner", "pose_box", *PLANNER_KEYS, *POSE_BOX_KEYS}
        top = {**BEFORE_FLYABLE_CHECK, **tuples({k: v for k, v in config.items()
                                                 if k not in nested})}
        forest = ForestConfig(**{**ISLAND_FIELDS, **tuples(config["forest"])})
        return StudyConfig(**top, forest=forest, planner=_planner_of_json(config),
                           pose_box=_pose_box_of_json(config))
    except InputError as error:
        raise InputError(source, f"config.{error.field}", error.message) from None
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(source, "config", f"cannot rebuild the study's configuration ({exc})"
                         ) from None


def _run_from_json(entry: dict, intrinsics) -> RunResult:
    def cameras(items) -> tuple[Camera, ...]:
        return tuple(Camera(c["position_m"], c["pitch_deg"], c["yaw_deg"], intrinsics,
                            c["name"]) for c in items)

    def rows(items) -> tuple[tuple[int, ...], ...]:
        return tuple(tuple(int(v) for v in row) for row in items)

    def extent_rows(items) -> tuple[tuple[float, ...], ...]:
        return tuple(tuple(float(v) for v in row) for row in items)

    methods = {name: MethodResult(
        method=name, cameras=cameras(m["cameras"]),
        targets_seen=tuple(int(v) for v in m["targets_seen"]),
        target_pixels=tuple(int(v) for v in m["target_pixels"]),
        fitness=tuple(float(v) for v in m["fitness"]),
        histories=tuple(tuple((float(a), float(b)) for a, b in h) for h in m["histories"]),
        seconds=float(m["seconds"]), pixels_per_camera=rows(m["pixels_per_camera"]),
        extents_per_camera=extent_rows(m["extents_per_camera"]),
        targets_detected={int(e): tuple(int(v) for v in counts)
                          for e, counts in m["targets_detected"].items()},
        targets_seen_flown=tuple(int(v) for v in m["targets_seen_flown"]),
        # Studies before the check of flyable views have no such field.
        unflyable_views=tuple(int(v) for v in m.get("unflyable_views", ())))
        for name, m in entry["methods"].items()}
    return RunResult(run=int(entry["run"]), initial=cameras(entry["initial_cameras"]),
                     initial_pixels=rows(entry["initial_pixels"]), methods=methods,
                     initial_extents=extent_rows(entry["initial_extents"]),
                     n_faces=int(entry["n_faces"]), n_targets=int(entry["n_targets"]),
                     seconds=float(entry["seconds"]),
                     ceiling=None if "ceiling" not in entry else _ceiling_from_json(
                         entry["ceiling"]))


def summary_markdown(config: StudyConfig, results: Sequence[RunResult],
                     wall_s: float | None = None, command: str | None = None) -> str:
    """The table of mean/min/max targets seen after 0, 5, 10 and 20 views per method."""
    n_targets = results[0].n_targets if results else 0
    views = summary_views(config.views)
    partial = "" if len(results) == config.runs else f" (partial: {len(results)} of " \
        f"{config.runs} runs finished)"
    lines = [f"# Study: {len(results)} runs, {config.views} views per method, "
             f"{n_targets} targets per forest{partial}", ""]
    if command:
        lines += [f"Command: `{command}`", ""]
    if wall_s is not None:
        ceiling = " (the ceiling's included)" if config.ceiling_poses is not None else ""
        lines += [f"Wall time: {wall_s:.0f} s{ceiling}", ""]
    if config.prior_rings_m is not None:
        rings = ", ".join(f"{r:g}" for r in config.prior_rings_m)
        rule = config.planner.prior_discount
        discount = (f"by detection: w (1 - p)^m after m views, p = {rule.p_view:g}"
                    if rule.kind == "detection" else "by alpha: w alpha(m)")
        lines += [f"Targets drawn from a lost-person prior: rings R25, R50, R75, R95 = {rings} m "
                  "about an initial planning point drawn uniformly in each forest's area "
                  "(25 % of the probability in each of the first three rings, 20 % in the "
                  "fourth, 5 % out to 2 x R95). Methods \"with prior\" weight every vertex's "
                  f"fitness term by the same prior, discounted {discount}; the others plan "
                  "without it, from the same seed.", ""]
    if config.planner.max_gsd_m is not None:
        lines += [f"Planned with the resolution rule: a view sees a vertex only at a ground "
                  f"sample distance of at most {100.0 * config.planner.max_gsd_m:g} cm "
                  "(detection is judged by rendered pixels).", ""]
    headline = headline_extent_px(config)
    lines += _seen_table(results, views, headline)
    if headline != 1:
        # The paper's rule, one pixel, beside the headline.
        lines += ["", *_seen_table(results, views, 1)]
    extents = [e for e in config.detect_extent_px if e > 1]
    if extents and results:
        lines += ["", f"Targets seen with at least E pixels along their longest visible extent "
                  f"in one view (mean over runs) after {config.views} added views; "
                  f"E = {headline} is the first table above:", ""]
        lines.append("| method | " + " | ".join(f"E = {e}" for e in config.detect_extent_px)
                     + " |")
        lines.append("|---|" + "---|" * len(config.detect_extent_px))
        for method in results[0].methods:
            cells = [sum(r.methods[method].targets_detected[e][-1] for r in results)
                     / len(results) for e in config.detect_extent_px]
            lines.append(f"| {method} | " + " | ".join(f"{c:.1f}" for c in cells) + " |")
    if config.flyable_only and results:
        lines += ["", *_unflyable_table(results)]
    if any(r.ceiling is not None for r in results):
        lines += ["", *_ceiling_tables(results, views, headline)]
    if config.pose_noise is not None and results:
        sigma_m, sigma_deg = config.pose_noise
        lines += ["", f"Targets seen after {config.views} added views, as planned and as flown "
                  f"with pose errors of {sigma_m:g} m and {sigma_deg:g} degrees (mean "
                  "[min, max] over runs):", "", "| method | as planned | as flown | lost |",
                  "|---|---|---|---|"]
        for method in results[0].methods:
            planned = np.array([r.methods[method].targets_seen[-1] for r in results])
            flown = np.array([r.methods[method].targets_seen_flown[-1] for r in results])
            lines.append(f"| {method} | {planned.mean():.1f} | {flown.mean():.1f} "
                         f"[{flown.min()}, {flown.max()}] | {(planned - flown).mean():.1f} |")
    if config.robust is not None and results:
        lines += ["", *_robust_table(config, results)]
    lines += ["", "Target pixels summed over all cameras and targets after "
              f"{config.views} added views (mean over runs):", ""]
    lines += ["| method | pixels |", "|---|---|"]
    for method in (results[0].methods if results else {}):
        mean_pixels = sum(r.methods[method].target_pixels[-1] for r in results) / len(results)
        lines.append(f"| {method} | {mean_pixels:.0f} |")
    lines += ["", "Planning time per method and run (mean seconds):", "",
              "| method | seconds |", "|---|---|"]
    for method in (results[0].methods if results else {}):
        seconds = sum(r.methods[method].seconds for r in results) / len(results)
        lines.append(f"| {method} | {seconds:.1f} |")
    return "\n".join(lines) + "\n"


def _seen_table(results: Sequence[RunResult], views: Sequence[int], extent_px: int
                ) -> list[str]:
    """The table of targets seen after each N of ``views`` at ``extent_px`` pixels."""
    criterion = ("by at least one camera (one pixel: the paper's rule)" if extent_px == 1 else
                 f"with at least {extent_px} pixels along their longest visible extent in one "
                 "view" + (" (the Johnson criteria's detect)" if extent_px == 4 else ""))
    lines = [f"Targets seen {criterion}, mean [min, max] over runs, after the initial 36 nadir "
             "views plus N added views:", "",
             "| method | " + " | ".join(f"N = {v}" for v in views) + " |",
             "|---|" + "---|" * len(views)]
    for method, table in summarize(results, views, extent_px).items():
        cells = [f"{table[v][0]:.1f} [{table[v][1]}, {table[v][2]}]" for v in views]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return lines


def _unflyable_table(results: Sequence[RunResult]) -> list[str]:
    """Per method: the views that export could not fly on the true forest, mean per forest."""
    lines = [f"Views not counted: planned where the drone cannot fly, within export's "
             f"{FLIGHT_SAFETY.clearance_m:g} m clearance of the true forest or under "
             f"{FLIGHT_SAFETY.min_agl_m:g} m above the surface beneath (mean per forest; they "
             "detect nothing):", "", "| method | views not counted |", "|---|---|"]
    for method in results[0].methods:
        mean = np.mean([len(r.methods[method].unflyable_views) for r in results])
        lines.append(f"| {method} | {mean:.1f} |")
    return lines


def _ceiling_tables(results: Sequence[RunResult], views: Sequence[int], extent_px: int
                    ) -> list[str]:
    """The ceiling, the oracle and the informed reference per forest and their mean, and each
    method's mean as a share of the mean ceiling and of the mean oracle, at ``extent_px``."""
    with_ceiling = [r for r in results if r.ceiling is not None]
    added = [v for v in views if v > 0]
    n_poses = with_ceiling[0].ceiling.n_poses

    def counts(row: tuple[int, ...]) -> str:
        return " / ".join(str(row[v]) for v in added)

    nadir = [r.ceiling.oracle[extent_px][0] for r in with_ceiling]
    ceiling = [r.ceiling.ceiling[extent_px] for r in with_ceiling]
    oracle = np.array([[r.ceiling.oracle[extent_px][v] for v in added] for r in with_ceiling])
    informed = np.array([[r.ceiling.informed[extent_px][v] for v in added]
                         for r in with_ceiling])
    n_label = " / ".join(str(v) for v in added)
    lines = [f"What is reachable at all, at {extent_px} px, per forest: the ceiling (targets "
             f"the nadir grid or any of {n_poses} seeded safe poses over the pose box sees), "
             "the oracle (the best N of those poses, chosen by someone who knows where the "
             "targets are) and the informed reference (chosen from them knowing where targets "
             "are likely to lie, not where these lie), after N added views:", "",
             f"| forest | nadir grid | ceiling | oracle, N = {n_label} | "
             f"informed, N = {n_label} |", "|---|---|---|---|---|"]
    for r in with_ceiling:
        lines.append(f"| {r.run} | {r.ceiling.oracle[extent_px][0]} | "
                     f"{r.ceiling.ceiling[extent_px]} | {counts(r.ceiling.oracle[extent_px])} | "
                     f"{counts(r.ceiling.informed[extent_px])} |")
    mean_oracle, mean_informed = oracle.mean(axis=0), informed.mean(axis=0)
    lines.append(f"| mean | {np.mean(nadir):.1f} | {np.mean(ceiling):.1f} | "
                 + " / ".join(f"{v:.1f}" for v in mean_oracle) + " | "
                 + " / ".join(f"{v:.1f}" for v in mean_informed) + " |")
    lines += ["", f"Each method as a share of the ceiling and of the oracle at {extent_px} px "
              "(its mean count over these forests against their mean ceiling, and against "
              "the oracle's mean at the same N):", "",
              "| method | " + " | ".join(f"N = {v}: ceiling, oracle" for v in added) + " |",
              "|---|" + "---|" * len(added)]
    for method, table in summarize(with_ceiling, added, extent_px).items():
        cells = [f"{_share(table[v][0], np.mean(ceiling))}, {_share(table[v][0], o)}"
                 for v, o in zip(added, mean_oracle, strict=True)]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    seconds = np.mean([r.ceiling.seconds for r in with_ceiling])
    lines += ["", f"ceiling: {seconds:.0f} s per forest, outside the study's time (its "
              f"{n_poses} poses' detections and the informed reference's redrawn targets)."]
    return lines


def _share(count: float, of: float) -> str:
    """``count`` as a percentage of ``of`` ("-" where ``of`` is 0: nothing to reach)."""
    return f"{count / of:.0%}" if of > 0 else "-"


def _robust_table(config: StudyConfig, results: Sequence[RunResult]) -> list[str]:
    """Plain against robust plans of each planned method: targets seen after N views as
    planned and, with pose noise, as flown; and planning time."""
    sigma_m, sigma_deg = config.robust
    flown = config.pose_noise is not None
    header = (f"Plain against robust plans (pose errors of {sigma_m:g} m and {sigma_deg:g} "
              f"degrees, {config.planner.robust_copies} copies): targets seen after N added views, "
              "mean over runs")
    if flown:
        header += (f", as planned and as flown with pose errors of {config.pose_noise[0]:g} m "
                   f"and {config.pose_noise[1]:g} degrees; robust - plain as flown: mean "
                   "[min, max] over runs")
    columns = ["plain, planned", "robust, planned"]
    if flown:
        columns += ["plain, flown", "robust, flown", "robust - plain, flown"]
    columns += ["plain s", "robust s"]
    lines = [header + ":", "", "| method | N | " + " | ".join(columns) + " |",
             "|---|---|" + "---|" * len(columns)]
    for plain in results[0].methods:
        method, model = method_of(plain)
        robust = result_name(method, model, robust=True)
        if method not in PLANNED_METHODS or robust not in results[0].methods:
            continue
        for views in summary_views(config.views)[1:]:
            def seen(name: str, as_flown: bool = False, views: int = views) -> np.ndarray:
                return np.array([(r.methods[name].targets_seen_flown if as_flown
                                  else r.methods[name].targets_seen)[views] for r in results])

            cells = [f"{seen(plain).mean():.1f}", f"{seen(robust).mean():.1f}"]
            if flown:
                gain = seen(robust, True) - seen(plain, True)
                cells += [f"{seen(plain, True).mean():.1f}", f"{seen(robust, True).mean():.1f}",
                          f"{gain.mean():+.1f} [{gain.min():+d}, {gain.max():+d}]"]
            cells += [f"{np.mean([r.methods[name].seconds for r in results]):.1f}"
                      for name in (plain, robust)]
            lines.append(f"| {plain} | {views} | " + " | ".join(cells) + " |")
    return lines

