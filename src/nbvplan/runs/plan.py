"""The ``plan`` run: next best views by the evolutionary search, saved view by view.

Writes ``plan.json`` (initial cameras, then the planned ones, and the mesh frame) and
``checkpoint.json`` after every view, and ``convergence.png`` at the end; with search segments,
also their table and map before and after the planned views (``segments.csv``,
``segments.json``, ``segments_map.png``: :mod:`nbvplan.runs.coverage`). With ``resume`` it goes
on after the last view an interrupted run with the same inputs and options saved (a search
area counts: its box, or its file by its bytes). With a search area the fitness, the default
pose box and the segment table keep to it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nbvplan.altitude import DEFAULT_MAX_AGL_M
from nbvplan.camera_presets import camera_preset
from nbvplan.checks import check_choice, check_integer, check_interval, check_number
from nbvplan.errors import InputError
from nbvplan.fitness import FITNESS_KINDS
from nbvplan.io.atomic import ensure_writable_dir
from nbvplan.io.cameras import CameraFile, CameraRecord, write_camera_file
from nbvplan.io.checkpoint import UNUSED, input_fingerprint, options_record
from nbvplan.io.plan_file import plan_camera_file
from nbvplan.optimize import EvolutionConfig, GenerationStats, SearchBounds
from nbvplan.planner import PlannerConfig, default_bounds, plan_views
from nbvplan.planner_config import DEFAULT_ROBUST_COPIES, DEFAULT_SEARCH_VERTICES, Plan, PlannedView
from nbvplan.pose_box import DEFAULT_AREA_MARGIN_M, DEFAULT_CLEARANCE_M, DEFAULT_PITCH_RANGE_DEG
from nbvplan.roi import ROI_KINDS
from nbvplan.runs.coverage import (
    GroundOptions,
    check_segments_path,
    gsd_limit_m,
    prepare_plan_segments,
    write_plan_segments,
)
from nbvplan.runs.inputs import (
    CameraSource,
    SceneModel,
    SearchAreaOptions,
    load_planning_inputs,
)
from nbvplan.runs.prior import PriorOptions
from nbvplan.runs.resume import PLAN_NAME, PlanProgress, free_view_names, resume_views

MAX_MARGIN_M = 1e4
"""Largest margin around the mesh footprint, metres."""


@dataclass(frozen=True)
class PlanOptions:
    """What ``plan`` plans and how; the defaults are the command line's."""

    views: int = 20
    """How many next best views to plan."""
    fitness: str = "visibility"
    """One of :data:`~nbvplan.fitness.FITNESS_KINDS`: J_v (visibility) or J_d (geometry)."""
    area_m: tuple[float, float, float, float] | None = None
    """Camera x/y bounds (x0, y0, x1, y1), metres; None: the search area's bounding box, else
    the mesh footprint, grown by ``margin_m``."""
    margin_m: float = DEFAULT_AREA_MARGIN_M
    """How far the default x/y bounds extend beyond the search area (else the mesh
    footprint), metres."""
    search_area: SearchAreaOptions = field(default_factory=SearchAreaOptions)
    """Where the person is searched for: the fitness counts only the vertices of ``roi`` in
    it, and the default pose box is its bounding box grown by ``margin_m``; the mesh may reach
    beyond it. None given: the whole mesh."""
    z_range_m: tuple[float, float] | None = None
    """Camera altitude band in the mesh frame (a fixed z); None: ``agl_range_m`` or the
    planner's default band."""
    agl_range_m: tuple[float, float] | None = None
    """Camera height above the ground beneath it (the mesh's lowest surface, or the ground
    model); None: ``z_range_m`` or the default band, terrain-following: from ``clearance_m``
    above the highest surface within ``DEFAULT_CLEARANCE_RADIUS_M`` (15 m) of the camera,
    20 m high."""
    clearance_m: float = DEFAULT_CLEARANCE_M
    """How far the default band starts above the highest surface (canopy included) within
    ``DEFAULT_CLEARANCE_RADIUS_M`` of the camera, metres."""
    max_agl_m: float = DEFAULT_MAX_AGL_M
    """No default view flies higher than this above the ground beneath it, and
    ``agl_range_m`` may not reach above it, metres (the drone limit of most countries)."""
    unknown_clearance_m: float | None = None
    """None: no view stands over ground the mesh does not cover (:mod:`nbvplan.known_space`);
    else views may, at least this far above the highest surface within
    ``DEFAULT_UNKNOWN_RADIUS_M`` (15 m) of the nearest covered cell, metres."""
    column_clearance_m: float | None = None
    """With the default band: let views stand below its floor down canopy gaps whose
    vertical column keeps this distance from every surface, metres (the flight climbs the
    column); None: never."""
    pitch_range_deg: tuple[float, float] = DEFAULT_PITCH_RANGE_DEG
    """Gimbal pitch range, degrees (-90 = nadir)."""
    roi: str = "all"
    """One of :data:`~nbvplan.roi.ROI_KINDS`: the vertices the fitness counts (``ground``
    with a ground model: the model's vertices)."""
    model: SceneModel = field(default_factory=SceneModel)
    """What the planner makes of the mesh: the ground under it and its canopy."""
    evolution: EvolutionConfig = field(default_factory=EvolutionConfig)
    """The evolutionary search's settings."""
    exact: bool = False
    """Score every candidate exactly (the reference path)."""
    search_vertices: int = DEFAULT_SEARCH_VERTICES
    """Vertices the default search scores candidates on (0: every vertex of the region, from
    the depth table; slower, nearer the exact search on large dense crowns)."""
    table_grid: int | None = None
    """Direction bins per side of the default search's depth table (G x G over the sphere);
    None: the planner's choice for the pose box (:func:`~nbvplan.pose_box.table_grid_for`:
    32 where the box reaches below the mesh's surface, else 16)."""
    robust: tuple[float, float] | None = None
    """(sigma_m, sigma_deg): score each candidate by its mean fitness over ``robust_copies``
    perturbed copies of its pose (``PlannerConfig.robust``); None: as it is."""
    robust_copies: int = DEFAULT_ROBUST_COPIES
    """Perturbed copies per candidate with ``robust``."""
    camera: str | None = None
    """The camera that takes the planned photos: a :data:`~nbvplan.camera_presets.PRESETS`
    name; None: the camera file's intrinsics."""
    max_gsd_cm: float | None = None
    """The resolution rule, centimetres per pixel: a view sees a vertex only where its ground
    sample distance there is at most this, in the fitness, the view counts and the segment
    table (:attr:`~nbvplan.planner.PlannerConfig.max_gsd_m`); None = off (the paper's rule)."""
    n_threads: int | None = None
    """Threads; None = every core. Never changes the plan."""
    seed: int = 0
    """Seed of the search; the same seed gives the same plan."""
    segments: Path | None = None
    """Search segments (GeoJSON or KML polygons) to write the table for; never changes the
    plan."""
    ground_cells: GroundOptions = field(default_factory=GroundOptions)
    """Cell size and POD model of the segment table."""
    prior: PriorOptions = field(default_factory=PriorOptions)
    """The lost-person prior that weights each vertex's fitness term (none by default)."""

    def __post_init__(self) -> None:
        check_integer("views", self.views, 1)
        check_segments_path(self.segments)
        check_integer("seed", self.seed, 0)
        check_choice("fitness", self.fitness, FITNESS_KINDS)
        check_choice("roi", self.roi, ROI_KINDS)
        check_integer("search_vertices", self.search_vertices, 0, 1 << 40)
        if self.table_grid is not None:
            check_integer("table_grid", self.table_grid, 2, 256)
        check_number("margin_m", self.margin_m, 0.0, MAX_MARGIN_M)
        check_number("clearance_m", self.clearance_m, 0.0, 1000.0)
        check_number("max_agl_m", self.max_agl_m, 0.0, 10_000.0, low_open=True)
        if self.unknown_clearance_m is not None:
            check_number("unknown_clearance_m", self.unknown_clearance_m, 0.0, 1000.0)
        if self.column_clearance_m is not None:
            check_number("column_clearance_m", self.column_clearance_m, 0.0, 100.0)
        gsd_limit_m(self.max_gsd_cm)
        if self.z_range_m is not None and self.agl_range_m is not None:
            raise InputError("", "agl_range_m", "give `z_range_m` or `agl_range_m`, not both")
        if self.agl_range_m is not None:
            low, high = check_interval("agl_range_m", self.agl_range_m, 0.0)
            if high > self.max_agl_m:
                raise InputError("", "agl_range_m", f"reaches {high:g} m above ground, over "
                                 f"the limit of {self.max_agl_m:g} m (`max_agl_m`)")
        if self.n_threads is not None:
            check_integer("n_threads", self.n_threads, 1)
        self.planner_config()  # checks robust and robust_copies
        # The ranges themselves are checked before anything is loaded.
        area = self.area_m
        SearchBounds(x_m=area[0::2] if area else (0, 1), y_m=area[1::2] if area else (0, 1),
                     z_m=self.z_range_m or (0, 1), pitch_deg=self.pitch_range_deg)

    def planner_config(self) -> PlannerConfig:
        return PlannerConfig(fitness=self.fitness, n_threads=self.n_threads, exact=self.exact,
                             evolution=self.evolution, search_vertices=self.search_vertices,
                             table_grid=self.table_grid,
                             robust=self.robust, robust_copies=self.robust_copies,
                             prior_discount=self.prior.planner_discount(
                                 self.ground_cells.p_view),
                             max_gsd_m=gsd_limit_m(self.max_gsd_cm))

    def robust_record(self) -> tuple[float, float, int] | None:
        """(sigma_m, sigma_deg, copies) of a robust plan, as plan.json records them."""
        return None if self.robust is None else (*self.robust, self.robust_copies)

    def fingerprint_options(self, table_grid: int | None = None) -> dict:
        """The options as the resume fingerprint holds them (:func:`options_record`): every
        field but :data:`NOT_IN_FINGERPRINT` and those of no effect here
        (:meth:`fingerprint_values`), with ``table_grid`` the grid the search uses
        (:meth:`PlannerConfig.search_table_grid`; None: exact), so that a grid given as the
        one the planner would choose is the same plan."""
        return options_record(dataclasses.replace(self, table_grid=table_grid),
                              NOT_IN_FINGERPRINT)

    def fingerprint_values(self) -> dict[str, object]:
        """For :func:`options_record`: ``p_view`` counts only where it weighs the prior
        (:func:`prior_fingerprint_values`); the model's and the prior's own rules are
        theirs."""
        return prior_fingerprint_values(self.prior)


NOT_IN_FINGERPRINT = frozenset({"n_threads", "segments", "ground_cells.cell_m"})
"""The fields of :class:`PlanOptions` (and :class:`~nbvplan.runs.select.SelectOptions`) that
never change the plan, left out of the resume fingerprint: threads, and the segment table
written beside the plan (its segments and cells: ``cell_m`` sizes only the table's cells,
never the fitness, which counts vertices). Every other field counts, but where the options'
``fingerprint_values`` leave one out for the configuration (:func:`options_record`)."""


def prior_fingerprint_values(prior: PriorOptions) -> dict[str, object]:
    """``ground_cells.p_view`` of no effect on the plan (left out of the fingerprint) unless
    ``prior`` is discounted by detection (:attr:`PriorOptions.weighs_by_p_view`): without a
    prior, or with ``alpha``, it shapes only the segment table."""
    return {} if prior.weighs_by_p_view else {"ground_cells.p_view": UNUSED}


class PlanListener:
    """What a run tells as it goes; the command line draws progress bars from it."""

    def started(self, n_done: int, n_total: int) -> None:
        """Planning starts with ``n_done`` of ``n_total`` views already finished (resume)."""

    def generation(self, step: int, stats: GenerationStats) -> None:
        """One generation of the search for view ``step`` finished."""

    def view(self, view: PlannedView) -> None:
        """A view was placed (and saved)."""


@dataclass(frozen=True)
class PlanRun:
    """What a plan run computed and wrote."""

    plan: Plan
    out_dir: Path
    written: tuple[Path, ...]


def source_fingerprint_options(source: CameraSource) -> dict:
    """A camera source's reading options as JSON types, for the input fingerprint."""
    model = source.camera_model
    origin = source.origin
    frame = source.frame
    options = {"camera_model": None if model is None else
               [model.width_px, model.height_px, model.focal_px, model.cx_px, model.cy_px],
               "origin": None if origin is None else
               [origin.lat_deg, origin.lon_deg, origin.alt_m]}
    if frame is not None and frame.crs is not None:
        options["frame"] = [frame.crs, *frame.offset_m]
    return options


def input_files(mesh: Path, cameras: CameraSource, model: SceneModel,
                prior: PriorOptions | None = None,
                search_area: SearchAreaOptions | None = None) -> list[Path]:
    """The files a run reads, for its fingerprint."""
    return [mesh, cameras.path, *cameras.more_paths,
            *([model.ground_file] if model.ground_file else []),
            *(prior.input_files() if prior is not None else []),
            *(search_area.input_files() if search_area is not None else [])]


def run_plan(mesh: Path, cameras: CameraSource, options: PlanOptions, out: Path,
             resume: bool = False, listener: PlanListener | None = None) -> PlanRun:
    """Plan ``options.views`` views on ``mesh`` after ``cameras``, into the folder ``out``."""
    listener = listener or PlanListener()
    inputs = load_planning_inputs(mesh, cameras, options.model)
    area = options.search_area.polygon(inputs.scene, inputs.frame, options.roi)
    segments = prepare_plan_segments(options.segments, inputs.scene, inputs.frame, mesh,
                                     options.ground_cells, area)
    prior = options.prior.densities(inputs.scene, inputs.frame, options.roi)
    prior_record = options.prior.record(options.ground_cells.p_view)
    placed, camera_file = inputs.placed, inputs.camera_file
    bounds = default_bounds(inputs.scene, options.area_m, options.z_range_m,
                            options.pitch_range_deg, margin_m=options.margin_m,
                            agl_range_m=options.agl_range_m, ground=inputs.ground,
                            clearance_m=options.clearance_m, max_agl_m=options.max_agl_m,
                            unknown_clearance_m=options.unknown_clearance_m,
                            column_clearance_m=options.column_clearance_m,
                            search_area=area)
    # After the pose box: the fingerprint holds the grid the search uses in it.
    config = options.planner_config()
    table_grid = config.search_table_grid(inputs.scene, bounds)
    fingerprint = input_fingerprint("plan", input_files(mesh, cameras, options.model,
                                                        options.prior, options.search_area), {
        "options": options.fingerprint_options(table_grid),
        "source": source_fingerprint_options(cameras)})
    out_dir = ensure_writable_dir(out)
    first_step = 1 + max((r.step or 0 for r in placed if r.role == "planned"), default=0)
    names = free_view_names({r.camera.name for r in camera_file.cameras}, first_step,
                            options.views)
    rng = np.random.default_rng(options.seed)
    done = resume_views(out_dir, "plan", fingerprint, rng, names) if resume else []
    progress = PlanProgress(out_dir, "plan", fingerprint, camera_file, placed, done,
                            options.views, rng, prior_record, options.robust_record(),
                            bounds)

    def on_view(view: PlannedView) -> None:
        progress.save(view)
        listener.view(view)

    listener.started(len(done), options.views)
    planned_intrinsics = (camera_file.intrinsics if options.camera is None
                          else camera_preset(options.camera).intrinsics())
    plan = plan_views(inputs.scene, [r.camera for r in placed], planned_intrinsics,
                      options.views, bounds, rng,
                      dataclasses.replace(config, table_grid=table_grid),
                      roi=options.roi,
                      on_view=on_view, on_generation=listener.generation,
                      first_step=first_step, view_names=names, done=done, prior=prior,
                      search_area=area)
    written = write_plan_outputs(out_dir, plan, camera_file, placed, prior_record,
                                 options.robust_record())
    if segments is not None:
        written += write_plan_segments(out_dir, segments, inputs.scene,
                                       [r.camera for r in placed],
                                       [v.camera for v in plan.views], options.n_threads,
                                       f"Ground coverage: before and after {len(plan.views)} "
                                       "planned views", gsd_limit_m(options.max_gsd_cm))
    return PlanRun(plan, out_dir, written)


def write_plan_outputs(out_dir: Path, plan: Plan, camera_file: CameraFile,
                       placed: list[CameraRecord], prior: dict | None = None,
                       robust: tuple[float, float, int] | None = None) -> tuple[Path, ...]:
    """plan.json (``prior``: the record of the lost-person prior, and ``robust``: as
    :func:`plan_camera_file` takes it, in every planned view) and, for the evolutionary
    search, convergence.png (first, middle and last view's max and mean fitness per
    generation)."""
    from nbvplan.report.figures import convergence_figure, representative_steps

    write_camera_file(out_dir / PLAN_NAME, plan_camera_file(
        plan.views, camera_file.intrinsics, placed, camera_file.frame, prior, robust,
        plan.bounds))
    written = [out_dir / PLAN_NAME]
    if plan.views and plan.views[0].history:
        by_step = {view.step: view for view in plan.views}
        steps = [plan.views[i - 1].step for i in representative_steps(len(plan.views))]
        convergence_figure({s: [(g.max_fitness, g.mean_fitness) for g in by_step[s].history]
                            for s in steps}, out_dir / "convergence.png",
                           title=f"EA convergence ({plan.fitness} fitness)")
        written.append(out_dir / "convergence.png")
    return tuple(written)
