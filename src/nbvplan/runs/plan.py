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

from nbvplan.camera_presets import camera_preset
from nbvplan.checks import check_choice, check_integer
from nbvplan.errors import InputError
from nbvplan.fitness import PriorDiscount
from nbvplan.io.atomic import ensure_writable_dir
from nbvplan.io.cameras import CameraFile, CameraRecord, write_camera_file
from nbvplan.io.checkpoint import UNUSED, input_fingerprint, options_record
from nbvplan.io.plan_file import plan_camera_file
from nbvplan.optimize import GenerationStats
from nbvplan.planner import PlannerConfig, plan_views
from nbvplan.planner_config import Plan, PlannedView
from nbvplan.pose_box import PoseBoxOptions
from nbvplan.roi import ROI_KINDS
from nbvplan.runs.coverage import (
    GroundOptions,
    check_segments_path,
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


@dataclass(frozen=True)
class PlanOptions:
    """What ``plan`` plans and how; the defaults are the command line's.

    One tree, in the core's units, each value checked where it is defined: the planner's
    settings (:class:`~nbvplan.planner_config.PlannerConfig`: the fitness, the search, the
    resolution rule in metres), the pose box (:class:`~nbvplan.pose_box.PoseBoxOptions`), the
    scene model, the search area, the lost-person prior, and what is written beside the plan
    (``segments``, ``ground_cells``). ``select`` shares its pieces
    (:class:`~nbvplan.runs.select.SelectOptions`), the study the planner's and the pose box's
    (:class:`~nbvplan.sim.study.StudyConfig`)."""

    views: int = 20
    """How many next best views to plan."""
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    """The fitness and the search's settings. Its ``prior_discount`` stays the default: the
    planner's discount is ``prior.discount`` with ``ground_cells.p_view``
    (:meth:`planner_config`), since one probability of detection serves the segment table and
    the discount."""
    pose_box: PoseBoxOptions = field(default_factory=PoseBoxOptions)
    """Where the views may stand and how they may point; without ``pose_box.area_m``, x and y
    over the search area's bounding box (else the mesh footprint) grown by its margin."""
    search_area: SearchAreaOptions = field(default_factory=SearchAreaOptions)
    """Where the person is searched for: the fitness counts only the vertices of ``roi`` in
    it, and the default pose box is its bounding box grown by the margin; the mesh may reach
    beyond it. None given: the whole mesh."""
    roi: str = "all"
    """One of :data:`~nbvplan.roi.ROI_KINDS`: the vertices the fitness counts (``ground``
    with a ground model: the model's vertices)."""
    model: SceneModel = field(default_factory=SceneModel)
    """What the planner makes of the mesh: the ground under it and its canopy."""
    camera: str | None = None
    """The camera that takes the planned photos: a :data:`~nbvplan.camera_presets.PRESETS`
    name; None: the camera file's intrinsics."""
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
        check_choice("roi", self.roi, ROI_KINDS)
        check_derived_discount(self.planner)

    def planner_config(self) -> PlannerConfig:
        """``planner`` with the prior's discount (``prior.discount``, ``ground_cells.p_view``)."""
        return planner_with_prior(self.planner, self.prior, self.ground_cells)

    def robust_record(self) -> tuple[float, float, int] | None:
        """(sigma_m, sigma_deg, copies) of a robust plan, as plan.json records them."""
        robust = self.planner.robust
        return None if robust is None else (*robust, self.planner.robust_copies)

    def fingerprint_options(self, table_grid: int | None = None) -> dict:
        """The options as the resume fingerprint holds them (:func:`options_record`): every
        field but :data:`NOT_IN_FINGERPRINT` and those of no effect here
        (:meth:`fingerprint_values`), with ``planner.table_grid`` the grid the search uses
        (:meth:`PlannerConfig.search_table_grid`; None: exact), so that a grid given as the
        one the planner would choose is the same plan."""
        planner = dataclasses.replace(self.planner, table_grid=table_grid)
        return options_record(dataclasses.replace(self, planner=planner), NOT_IN_FINGERPRINT)

    def fingerprint_values(self) -> dict[str, object]:
        """For :func:`options_record`: ``p_view`` counts only where it weighs the prior
        (:func:`prior_fingerprint_values`); the model's and the prior's own rules are
        theirs."""
        return prior_fingerprint_values(self.prior)


DERIVED_FIELDS = frozenset({"planner.prior_discount"})
"""The fields of :class:`PlanOptions` (and :class:`~nbvplan.runs.select.SelectOptions`) that
other fields set (:meth:`PlanOptions.planner_config`): left at their defaults, they are no
options of their own, and the fingerprint holds the fields that set them."""


def check_derived_discount(planner: PlannerConfig) -> None:
    """Refuse a ``planner.prior_discount`` given in a plan's or a selection's options: the
    prior's own fields set it (:data:`DERIVED_FIELDS`)."""
    if planner.prior_discount != PriorDiscount():
        raise InputError("", "planner.prior_discount", "is set by `prior.discount` and "
                         "`ground_cells.p_view`; leave it at its default")


def planner_with_prior(planner: PlannerConfig, prior: PriorOptions,
                       ground_cells: GroundOptions) -> PlannerConfig:
    """``planner`` with the discount of ``prior`` and the POD model's ``p_view``."""
    return dataclasses.replace(planner,
                               prior_discount=prior.planner_discount(ground_cells.p_view))


NOT_IN_FINGERPRINT = frozenset({"planner.n_threads", "segments", "ground_cells.cell_m",
                                *DERIVED_FIELDS})
"""The fields of :class:`PlanOptions` (and :class:`~nbvplan.runs.select.SelectOptions`) that
never change the plan, left out of the resume fingerprint: threads, and the segment table
written beside the plan (its segments and cells: ``cell_m`` sizes only the table's cells,
never the fitness, which counts vertices), and the :data:`DERIVED_FIELDS`, held by the fields
that set them. Every other field counts, but where the options' ``fingerprint_values`` leave
one out for the configuration (:func:`options_record`)."""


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
    bounds = options.pose_box.bounds(inputs.scene, inputs.ground, area)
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
                                       [v.camera for v in plan.views], config,
                                       f"Ground coverage: before and after {len(plan.views)} "
                                       "planned views")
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
