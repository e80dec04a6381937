"""A Plan as a camera file (``plan.json``) and as a ranking CSV.

``plan.json`` is an ordinary camera file: the cameras that were already placed (as they came
in), then the planned ones with ``role: planned``, ``step`` and ``fitness``, plus per-view numbers
as extra keys (``n_seen``, ``n_newly_seen``, ``n_evaluations`` and the search ``history`` as
[max, mean] per generation; ``prior``: the lost-person prior the plan weighted its fitness
by, when it had one; for a robust plan ``robust``: its ``sigma_m``, ``sigma_deg``, ``copies``
and the view's ``mean_fitness`` over them; when the plan had one, its resolution rule
``max_gsd_cm``; for the evolutionary search ``band``: the altitude band at the view and
whether it stands over ground the mesh covers, which export keeps to), so a plan can be fed
back to plan more views.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from nbvplan.camera import Intrinsics
from nbvplan.errors import InputError
from nbvplan.io.atomic import write_text_atomic
from nbvplan.io.cameras import CameraFile, CameraRecord, GeoOrigin, MeshFrame
from nbvplan.optimize import GenerationStats, SearchBounds
from nbvplan.planner_config import Plan, PlannedView


def band_record(bounds: SearchBounds, position_m) -> dict:
    """The altitude band at a view, as plan.json records it: ``reference`` (``z``: a fixed
    band; ``ground``: a range above the ground; ``floor``: the default band above the highest
    surface around), ``low_z_m`` and ``high_z_m`` (the lowest and highest z the band allows at
    the view's x, y, mesh frame), ``over_unknown`` (whether the view stands over ground the
    mesh does not cover, :mod:`nbvplan.known_space`) and ``climb_to_z_m`` (for a view down a
    gap's column, below the band's floor, the floor it climbs to before the next leg; else
    null)."""
    xy = np.asarray(position_m, dtype=np.float64)[:2]
    low, high = bounds.band_at_m(xy)
    reference = "z" if bounds.altitude is None else bounds.altitude.reference
    over_unknown = (False if bounds.region is None
                    else not bool(bounds.region.known_at(xy)[0]))
    climb = (math.nan if bounds.altitude is None
             else float(bounds.altitude.climb_to_z_m(np.asarray(position_m))[0]))
    return {"reference": reference, "low_z_m": round(float(low[0]), 6),
            "high_z_m": round(float(high[0]), 6), "over_unknown": over_unknown,
            "climb_to_z_m": None if math.isnan(climb) else round(climb, 6)}


def planned_record(view: PlannedView, prior: Mapping | None = None,
                   robust: tuple[float, float, int] | None = None,
                   bounds: SearchBounds | None = None) -> CameraRecord:
    """The camera-file record of one planned view (``prior``: what the plan's lost-person prior
    was, JSON types; ``robust``: (sigma_m, sigma_deg, copies) of a robust plan; ``bounds``: the
    pose box it was planned in, whose band goes into the record: :func:`band_record`)."""
    extra: dict = {"n_seen": view.n_seen, "n_newly_seen": view.n_newly_seen,
                   "n_evaluations": view.n_evaluations}
    if bounds is not None:
        extra["band"] = band_record(bounds, view.camera.position_m)
    if prior is not None:
        extra["prior"] = dict(prior)
    if view.max_gsd_m is not None:
        extra["max_gsd_cm"] = round(100.0 * view.max_gsd_m, 9)
    if view.history:
        extra["history"] = [[g.max_fitness, g.mean_fitness] for g in view.history]
    if robust is not None and view.robust_fitness is not None:
        sigma_m, sigma_deg, copies = robust
        extra["robust"] = {"sigma_m": sigma_m, "sigma_deg": sigma_deg, "copies": copies,
                           "mean_fitness": view.robust_fitness}
    return CameraRecord(camera=view.camera, role="planned", step=view.step,
                        fitness=view.fitness, extra=extra)


def recorded_max_gsd_m(record: CameraRecord) -> float | None:
    """The resolution rule a planned view's record holds (``max_gsd_cm``, centimetres per
    pixel, as :func:`planned_record` writes it) in the core's metres; None where it holds
    none."""
    value = record.extra.get("max_gsd_cm")
    return None if value is None else float(value) / 100.0


def planned_view(record: CameraRecord, source: str = "") -> PlannedView:
    """The planned view of a ``planned`` record written by :func:`planned_record`."""
    extra = record.extra
    where = f"cameras[{record.camera.name}]"
    if record.role != "planned":
        raise InputError(source, f"{where}.role", "is not a planned camera")
    try:
        history = tuple(GenerationStats(generation, float(best), float(mean))
                        for generation, (best, mean) in enumerate(extra.get("history", ())))
        counts = {key: int(extra[key]) for key in ("n_seen", "n_newly_seen", "n_evaluations")}
        robust = extra.get("robust")
        robust_fitness = None if robust is None else float(robust["mean_fitness"])
        max_gsd_m = recorded_max_gsd_m(record)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(source, f"{where}.extra", f"lacks the planner's numbers ({exc})"
                         ) from None
    return PlannedView(step=record.step, camera=record.camera, fitness=record.fitness,
                       history=history, robust_fitness=robust_fitness, max_gsd_m=max_gsd_m,
                       **counts)


def plan_camera_file(views: Sequence[PlannedView], intrinsics: Intrinsics,
                     placed: Sequence[CameraRecord], frame: MeshFrame | GeoOrigin | None = None,
                     prior: Mapping | None = None,
                     robust: tuple[float, float, int] | None = None,
                     bounds: SearchBounds | None = None) -> CameraFile:
    """The camera file of a plan: the cameras placed before it, kept as they were (roles,
    steps, extra keys), then its planned views (all of them, or the first few of an
    unfinished plan), with the mesh frame they are in (a GeoOrigin: local ENU about it), so
    that ``export`` finds it; ``prior`` (the lost-person prior's record) and ``robust``
    ((sigma_m, sigma_deg, copies) of a robust plan) go into every planned view's record, and
    with ``bounds`` (the pose box of the search) each view's band (:func:`band_record`)."""
    if isinstance(frame, GeoOrigin):
        frame = MeshFrame.enu(frame)
    return CameraFile(intrinsics=intrinsics,
                      cameras=(*placed, *(planned_record(view, prior, robust, bounds)
                                          for view in views)),
                      frame=frame)


def write_ranking_csv(path: str | Path, plan: Plan) -> None:
    """``rank,photo,fitness,n_seen,n_newly_seen`` for the views brute force picked, best first
    (the photo is the candidate camera's name)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["rank", "photo", "fitness", "n_seen", "n_newly_seen"])
    for view in plan.views:
        writer.writerow([view.step, view.camera.name, repr(view.fitness), view.n_seen,
                         view.n_newly_seen])
    write_text_atomic(path, buffer.getvalue())
