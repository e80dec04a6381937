"""``nbvplan plan``, ``select`` and ``coverage``: planning on a mesh from the cameras flown.

Each command parses its options into the options dataclass of its run
(:mod:`nbvplan.runs.plan`, :mod:`nbvplan.runs.select`, :mod:`nbvplan.runs.coverage`), draws
progress bars from the run's callbacks and prints the summary; the run reads, computes and
writes.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.table import Table

from nbvplan.checks import check_integer
from nbvplan.cli.app import app
from nbvplan.cli.common import (
    RUN_FIELDS,
    CameraModelOption,
    Canopy,
    CrsOption,
    Fitness,
    LazyProgress,
    MeshArgument,
    OffsetOption,
    OriginOption,
    OutFolderOption,
    PlacedCamerasOption,
    PresetOption,
    PriorDiscountKind,
    ResumeOption,
    Roi,
    SearchAreaOption,
    SegmentsOption,
    camera_source,
    console,
    gsd_limit_m,
    handles_input_errors,
    option_errors,
    out_console,
    parse_numbers,
    prior_options,
    scene_model,
    search_area_options,
    summary_table,
    warnings_as_lines,
)
from nbvplan.cli.fields import cm_of_m, numbers_text, tree_option
from nbvplan.optimize import EvolutionConfig
from nbvplan.planner_config import PlannerConfig
from nbvplan.pose_box import PoseBoxOptions
from nbvplan.runs.coverage import CoverageOptions, GroundOptions
from nbvplan.runs.plan import PlanListener, PlanOptions
from nbvplan.runs.select import SelectOptions

PLAN_DEFAULTS = PlanOptions()
SELECT_DEFAULTS = SelectOptions()
COVERAGE_DEFAULTS = CoverageOptions()
_plan = functools.partial(tree_option, PlanOptions)
_select = functools.partial(tree_option, SelectOptions)
_coverage = functools.partial(tree_option, CoverageOptions)
PLAN_OPTION_NAMES = {"x_m": "--area", "y_m": "--area", "z_m": "--z-range",
                     "clearance_m": "--floor-clearance",
                     "pitch_deg": "--pitch-range", "area_m": "--area", "cell_m": "--cell",
                     "p_view": "--p-view"}
"""Configuration fields whose option is not named after the field (see option_name)."""


class _ProgressListener(PlanListener):
    """Progress bars of views (and, for the search, of generations within a view)."""

    def __init__(self, progress: LazyProgress, generations: int | None):
        self.progress, self.generations = progress, generations

    def started(self, n_done: int, n_total: int) -> None:
        self.view_task = self.progress.add_task("views", total=n_total, completed=n_done)
        self.gen_task = (None if self.generations is None else
                         self.progress.add_task("  generations", total=self.generations + 1))

    def generation(self, step, stats) -> None:
        if stats.generation == 0:
            self.progress.reset(self.gen_task, total=self.generations + 1)
        self.progress.update(self.gen_task, advance=1, info=f"max {stats.max_fitness:.4g}")

    def view(self, view) -> None:
        info = (f"last fitness {view.fitness:.4g}" if self.gen_task is not None
                else view.camera.name)
        self.progress.update(self.view_task, advance=1, info=info)


@app.command()
@handles_input_errors
def plan(
    mesh: MeshArgument,
    cameras: PlacedCamerasOption,
    out: OutFolderOption,
    camera: Annotated[str | None, _plan("camera", "--camera")] = PLAN_DEFAULTS.camera,
    camera_model: CameraModelOption = None,
    origin: OriginOption = None,
    crs: CrsOption = None,
    offset: OffsetOption = None,
    segments: Annotated[Path | None, _plan("segments", "--segments")] = PLAN_DEFAULTS.segments,
    search_area: SearchAreaOption = None,
    cell: Annotated[float, _plan("ground_cells.cell_m", "--cell")
                    ] = PLAN_DEFAULTS.ground_cells.cell_m,
    p_view: Annotated[float, _plan("ground_cells.p_view", "--p-view")
                      ] = PLAN_DEFAULTS.ground_cells.p_view,
    prior: Annotated[str | None, _plan("prior.prior", "--prior")] = PLAN_DEFAULTS.prior.prior,
    prior_rings: Annotated[str | None, _plan("prior.prior_rings_m", "--prior-rings",
                                             to_option=numbers_text)
                           ] = numbers_text(PLAN_DEFAULTS.prior.prior_rings_m),
    prior_discount: Annotated[PriorDiscountKind, _plan("prior.discount", "--prior-discount")
                              ] = PriorDiscountKind[PLAN_DEFAULTS.prior.discount],
    views: Annotated[int, _plan("views", "--views")] = PLAN_DEFAULTS.views,
    fitness: Annotated[Fitness, _plan("planner.fitness", "--fitness")
                       ] = Fitness[PLAN_DEFAULTS.planner.fitness],
    area: Annotated[str | None, _plan("pose_box.area_m", "--area", to_option=numbers_text)
                    ] = numbers_text(PLAN_DEFAULTS.pose_box.area_m),
    margin: Annotated[float, _plan("pose_box.margin_m", "--margin")
                      ] = PLAN_DEFAULTS.pose_box.margin_m,
    z_range: Annotated[str | None, _plan("pose_box.z_range_m", "--z-range",
                                         to_option=numbers_text)
                       ] = numbers_text(PLAN_DEFAULTS.pose_box.z_range_m),
    agl_range: Annotated[str | None, _plan("pose_box.agl_range_m", "--agl-range",
                                           to_option=numbers_text)
                         ] = numbers_text(PLAN_DEFAULTS.pose_box.agl_range_m),
    clearance: Annotated[float, _plan("pose_box.clearance_m", "--floor-clearance",
                                      "--clearance")] = PLAN_DEFAULTS.pose_box.clearance_m,
    max_agl: Annotated[float, _plan("pose_box.max_agl_m", "--max-agl")
                       ] = PLAN_DEFAULTS.pose_box.max_agl_m,
    unknown_clearance: Annotated[float | None, _plan(
        "pose_box.unknown_clearance_m", "--unknown-clearance", show_default=False)
    ] = PLAN_DEFAULTS.pose_box.unknown_clearance_m,
    column_clearance: Annotated[float | None, _plan(
        "pose_box.column_clearance_m", "--column-clearance", metavar="M", show_default=False)
    ] = PLAN_DEFAULTS.pose_box.column_clearance_m,
    pitch_range: Annotated[str, _plan("pose_box.pitch_range_deg", "--pitch-range",
                                      to_option=numbers_text)
                           ] = numbers_text(PLAN_DEFAULTS.pose_box.pitch_range_deg),
    population: Annotated[int, _plan("planner.evolution.population", "--population")
                          ] = PLAN_DEFAULTS.planner.evolution.population,
    generations: Annotated[int, _plan("planner.evolution.generations", "--generations")
                           ] = PLAN_DEFAULTS.planner.evolution.generations,
    roi: Annotated[Roi, _plan("roi", "--roi")] = Roi[PLAN_DEFAULTS.roi],
    ground: Annotated[str, _plan("model.ground", "--ground")] = PLAN_DEFAULTS.model.ground,
    canopy: Annotated[Canopy, _plan("model.canopy", "--canopy")
                      ] = Canopy[PLAN_DEFAULTS.model.canopy],
    max_gsd: Annotated[float | None, _plan("planner.max_gsd_m", "--max-gsd", metavar="CM",
                                           to_option=cm_of_m)
                       ] = cm_of_m(PLAN_DEFAULTS.planner.max_gsd_m),
    threads: Annotated[int | None, _plan("planner.n_threads", "--threads")
                       ] = PLAN_DEFAULTS.planner.n_threads,
    exact: Annotated[bool, _plan("planner.exact", "--exact")] = PLAN_DEFAULTS.planner.exact,
    search_vertices: Annotated[int, _plan("planner.search_vertices", "--search-vertices")
                               ] = PLAN_DEFAULTS.planner.search_vertices,
    table_grid: Annotated[int | None, _plan("planner.table_grid", "--table-grid",
                                            show_default=False)
                          ] = PLAN_DEFAULTS.planner.table_grid,
    robust: Annotated[str | None, _plan("planner.robust", "--robust", to_option=numbers_text)
                      ] = numbers_text(PLAN_DEFAULTS.planner.robust),
    robust_copies: Annotated[int, _plan("planner.robust_copies", "--robust-copies")
                             ] = PLAN_DEFAULTS.planner.robust_copies,
    resume: ResumeOption = False,
    seed: Annotated[int, _plan("seed", "--seed")] = PLAN_DEFAULTS.seed,
) -> None:
    """Plan next best views with the evolutionary search.

    Writes plan.json (and checkpoint.json) after every view, so an interrupted run keeps what
    it planned and goes on with --resume; with --segments, segments.csv, segments.json and
    segments_map.png at the end. Example:
    nbvplan plan scene.ply --cameras cameras.json --views 20 --out plan/
    """
    from nbvplan.runs.plan import run_plan

    with option_errors(PLAN_OPTION_NAMES):
        planner = PlannerConfig(
            fitness=fitness.value, n_threads=threads, exact=exact,
            evolution=EvolutionConfig(population=population, generations=generations),
            search_vertices=search_vertices, table_grid=table_grid,
            robust=parse_numbers(robust, 2, "--robust"), robust_copies=robust_copies,
            max_gsd_m=gsd_limit_m(max_gsd))
        pose_box = PoseBoxOptions(
            area_m=parse_numbers(area, 4, "--area"), margin_m=margin,
            z_range_m=parse_numbers(z_range, 2, "--z-range"),
            agl_range_m=parse_numbers(agl_range, 2, "--agl-range"), clearance_m=clearance,
            max_agl_m=max_agl, unknown_clearance_m=unknown_clearance,
            column_clearance_m=column_clearance,
            pitch_range_deg=parse_numbers(pitch_range, 2, "--pitch-range"))
        options = PlanOptions(
            views=views, planner=planner, pose_box=pose_box, roi=roi.value,
            model=scene_model(ground, canopy), seed=seed, segments=segments,
            search_area=search_area_options(search_area), camera=camera,
            ground_cells=GroundOptions(cell_m=cell, p_view=p_view),
            prior=prior_options(prior, prior_rings, prior_discount))
    source = camera_source(cameras, camera_model, origin, crs, offset, camera)
    with LazyProgress() as progress, warnings_as_lines(), option_errors(PLAN_OPTION_NAMES,
                                                                         RUN_FIELDS):
        run = run_plan(mesh, source, options, out, resume,
                       _ProgressListener(progress, generations))
    result = run.plan
    out_console.print(summary_table(result, f"{views} views, {fitness.value} fitness"))
    grid = "" if result.table_grid is None else f" ({result.table_grid} bins a side)"
    out_console.print(f"search: {result.search}{grid}")
    if result.bounds is not None and result.bounds.region is not None:
        over = result.bounds.region.count_unknown(
            np.array([v.camera.position_m[:2] for v in result.views]).reshape(-1, 2))
        unknown = options.pose_box.unknown_clearance_m
        rule = ("none may" if unknown is None else
                f"allowed {unknown:g} m above the highest surface near it")
        out_console.print(f"known space: {over} of {len(result.views)} views stand over ground "
                          f"the mesh does not cover ({rule})")
    inside = "" if search_area is None else " (in the search area)"
    out_console.print(f"ROI vertices{inside}: {result.n_roi_vertices}; "
                      f"seen by the initial cameras: "
                      f"{result.initial_seen}; after planning: "
                      f"{result.initial_seen + sum(v.n_newly_seen for v in result.views)}")
    _print_segments(run.out_dir / "segments.csv" if segments is not None else None)
    out_console.print(f"wrote {' and '.join(str(p) for p in run.written)}")


@app.command()
@handles_input_errors
def select(
    mesh: MeshArgument,
    cameras: PlacedCamerasOption,
    candidates: Annotated[Path, typer.Option(
        "--candidates", help="The candidate cameras: a folder of photos already taken, or any "
        "camera source --cameras takes.")],
    out: OutFolderOption,
    camera: PresetOption = None,
    camera_model: CameraModelOption = None,
    origin: OriginOption = None,
    crs: CrsOption = None,
    offset: OffsetOption = None,
    segments: Annotated[Path | None, _select("segments", "--segments")
                        ] = SELECT_DEFAULTS.segments,
    search_area: SearchAreaOption = None,
    cell: Annotated[float, _select("ground_cells.cell_m", "--cell")
                    ] = SELECT_DEFAULTS.ground_cells.cell_m,
    p_view: Annotated[float, _select("ground_cells.p_view", "--p-view")
                      ] = SELECT_DEFAULTS.ground_cells.p_view,
    prior: Annotated[str | None, _select("prior.prior", "--prior")
                     ] = SELECT_DEFAULTS.prior.prior,
    prior_rings: Annotated[str | None, _select("prior.prior_rings_m", "--prior-rings",
                                               to_option=numbers_text)
                           ] = numbers_text(SELECT_DEFAULTS.prior.prior_rings_m),
    prior_discount: Annotated[PriorDiscountKind, _select("prior.discount", "--prior-discount")
                              ] = PriorDiscountKind[SELECT_DEFAULTS.prior.discount],
    views: Annotated[int, _select("views", "--views")] = SELECT_DEFAULTS.views,
    fitness: Annotated[Fitness, _select("planner.fitness", "--fitness")
                       ] = Fitness[SELECT_DEFAULTS.planner.fitness],
    roi: Annotated[Roi, _select("roi", "--roi")] = Roi[SELECT_DEFAULTS.roi],
    ground: Annotated[str, _select("model.ground", "--ground")] = SELECT_DEFAULTS.model.ground,
    canopy: Annotated[Canopy, _select("model.canopy", "--canopy")
                      ] = Canopy[SELECT_DEFAULTS.model.canopy],
    max_gsd: Annotated[float | None, _select("planner.max_gsd_m", "--max-gsd", metavar="CM",
                                             to_option=cm_of_m)
                       ] = cm_of_m(SELECT_DEFAULTS.planner.max_gsd_m),
    threads: Annotated[int | None, _select("planner.n_threads", "--threads")
                       ] = SELECT_DEFAULTS.planner.n_threads,
    resume: ResumeOption = False,
    seed: Annotated[int, typer.Option("--seed", help="Unused by brute force; accepted for "
                                                     "symmetry.")] = 0,
) -> None:
    """Pick the best of a finite set of candidate cameras, greedily (brute force).

    Writes plan.json (and checkpoint.json) after every pick; --resume goes on after an
    interruption. Example:
    nbvplan select scene.ply --cameras initial.json --candidates photos.json --out sel/
    """
    from nbvplan.runs.select import run_select

    with option_errors(PLAN_OPTION_NAMES):
        check_integer("seed", seed, 0)
        planner = PlannerConfig(fitness=fitness.value, n_threads=threads,
                                max_gsd_m=gsd_limit_m(max_gsd))
        options = SelectOptions(views=views, planner=planner, roi=roi.value,
                                model=scene_model(ground, canopy), segments=segments,
                                search_area=search_area_options(search_area),
                                ground_cells=GroundOptions(cell_m=cell, p_view=p_view),
                                prior=prior_options(prior, prior_rings, prior_discount))
    placed = camera_source(cameras, camera_model, origin, crs, offset, camera)
    pool = camera_source(candidates, camera_model, origin, crs, offset, camera)
    with LazyProgress() as progress, warnings_as_lines(), option_errors(PLAN_OPTION_NAMES,
                                                                         RUN_FIELDS):
        run = run_select(mesh, placed, pool, options, out, resume,
                         _ProgressListener(progress, None))
    if run.n_left_out:
        console.print(f"note: {run.n_left_out} candidates share a name with a placed camera "
                      "and were left out")
    out_console.print(summary_table(run.plan, f"{len(run.plan.views)} of {run.n_candidates} "
                                              "candidates"))
    inside = "" if search_area is None else " (in the search area)"
    out_console.print(f"vertices seen{inside}: {100 * run.seen_share_initial:.1f} % by the initial "
                      f"cameras, {100 * run.seen_share_selected:.1f} % with the selected photos")
    _print_segments(run.out_dir / "segments.csv" if segments is not None else None)
    out_console.print(f"wrote {', '.join(p.name for p in run.written)} in {run.out_dir}")


@app.command()
@handles_input_errors
def coverage(
    mesh: MeshArgument,
    cameras: PlacedCamerasOption,
    out: Annotated[Path, typer.Option(
        "--out", help="Output file, its kind told from the suffix: .ply (the mesh with "
        "per-vertex camera counts as a scalar and colours), .tif (Cloud Optimized GeoTIFF: per "
        "ground cell of --cell, how many cameras see the ground there; nodata off the ground), "
        ".geojson or .kml (WGS84 polygons of the ground no camera sees, with their area in "
        "m2).")],
    camera_model: CameraModelOption = None,
    origin: OriginOption = None,
    crs: CrsOption = None,
    offset: OffsetOption = None,
    segments: SegmentsOption = None,
    search_area: SearchAreaOption = None,
    cell: Annotated[float, _coverage("ground.cell_m", "--cell")
                    ] = COVERAGE_DEFAULTS.ground.cell_m,
    p_view: Annotated[float, _coverage("ground.p_view", "--p-view")
                      ] = COVERAGE_DEFAULTS.ground.p_view,
    ground: Annotated[str, _coverage("model.ground", "--ground")
                      ] = COVERAGE_DEFAULTS.model.ground,
    canopy: Annotated[Canopy, _coverage("model.canopy", "--canopy")
                      ] = Canopy[COVERAGE_DEFAULTS.model.canopy],
    max_gsd: Annotated[float | None, _coverage("max_gsd_m", "--max-gsd", metavar="CM",
                                               to_option=cm_of_m)
                       ] = cm_of_m(COVERAGE_DEFAULTS.max_gsd_m),
    threads: Annotated[int | None, _coverage("n_threads", "--threads")
                       ] = COVERAGE_DEFAULTS.n_threads,
    seed: Annotated[int, typer.Option("--seed", help="Unused (coverage is "
                                                     "deterministic).")] = 0,
) -> None:
    """Count, per mesh vertex, the cameras that see it; write the mesh coloured by it (.ply)
    or the ground's coverage as a GIS layer (.tif, .geojson, .kml); with --segments, a table
    per search segment (<out stem>_segments.csv and .json).

    Examples: nbvplan coverage scene.ply --cameras plan/plan.json --out coverage.ply;
    nbvplan coverage scene.ply --cameras plan/plan.json --origin 47.1,8.5,410 --out cov.tif
    """
    from nbvplan.runs.coverage import ground_summary, run_coverage

    with option_errors(PLAN_OPTION_NAMES):
        check_integer("seed", seed, 0)
        options = CoverageOptions(model=scene_model(ground, canopy),
                                  ground=GroundOptions(cell_m=cell, p_view=p_view),
                                  n_threads=threads, max_gsd_m=gsd_limit_m(max_gsd),
                                  search_area=search_area_options(search_area))
    source = camera_source(cameras, camera_model, origin, crs, offset)
    with warnings_as_lines(), option_errors(PLAN_OPTION_NAMES, RUN_FIELDS):
        run = run_coverage(mesh, source, out, options, segments)
    inside = " in the search area" if run.in_search_area else ""
    table = Table(title=f"coverage of {run.n_vertices} vertices{inside} by {run.n_cameras} "
                        "cameras")
    for key in run.vertex_shares:
        table.add_column(f"seen by {key}", justify="right")
    table.add_row(*(f"{100 * v:.1f} %" for v in run.vertex_shares.values()))
    out_console.print(table)
    if run.ground is not None:
        grid = run.ground.grid
        area = float(grid.ground.sum()) * grid.cell_area_m2
        after = ground_summary(run.ground, p_view)["after"]
        out_console.print(
            f"ground{inside}: {area:.1f} m2 in {int(grid.ground.sum())} cells of "
            f"{grid.cell_m:g} m "
            f"({run.frame.map_crs}); seen by >= 1 camera {100 * after.seen[1]:.1f} %, "
            f">= 3 {100 * after.seen[3]:.1f} %"
            + (f"; unseen {run.unseen_area_m2:.1f} m2" if run.unseen_area_m2 is not None
               else ""), highlight=False, soft_wrap=True)
    if run.segments:
        _print_segments(run.written[1])
    out_console.print(f"wrote {', '.join(str(p) for p in run.written)}", highlight=False,
                      soft_wrap=True)


def _print_segments(csv_path: Path | None) -> None:
    """The segment table a run wrote, as a rich table."""
    import csv

    if csv_path is None or not csv_path.is_file():
        return
    with open(csv_path, newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    table = Table(title="search segments (shares of the ground; POD: probability of "
                        "detection)")
    for column in rows[0]:
        table.add_column(column.replace("_", " "), justify="left" if column == "segment"
                         else "right")
    for row in rows[1:]:
        table.add_row(*row)
    out_console.print(table)
