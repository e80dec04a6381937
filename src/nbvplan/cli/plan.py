"""``nbvplan plan``, ``select`` and ``coverage``: planning on a mesh from the cameras flown.

Each command parses its options into the options dataclass of its run
(:mod:`nbvplan.runs.plan`, :mod:`nbvplan.runs.select`, :mod:`nbvplan.runs.coverage`), draws
progress bars from the run's callbacks and prints the summary; the run reads, computes and
writes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.table import Table

from nbvplan import altitude, known_space
from nbvplan.checks import check_integer
from nbvplan.cli.app import app
from nbvplan.cli.common import (
    RUN_FIELDS,
    CameraModelOption,
    Canopy,
    CanopyOption,
    CellOption,
    ColumnClearanceOption,
    CrsOption,
    ExactOption,
    Fitness,
    GroundOption,
    LazyProgress,
    MaxGsdOption,
    MeshArgument,
    OffsetOption,
    OriginOption,
    OutFolderOption,
    PlacedCamerasOption,
    PresetOption,
    PriorDiscountKind,
    PriorDiscountOption,
    PriorOption,
    PriorRingsOption,
    PViewOption,
    ResumeOption,
    RobustCopiesOption,
    RobustOption,
    Roi,
    SearchAreaOption,
    SegmentsOption,
    ThreadsOption,
    camera_source,
    console,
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
from nbvplan.optimize import EvolutionConfig
from nbvplan.runs.coverage import CoverageOptions, GroundOptions
from nbvplan.runs.plan import PlanListener, PlanOptions
from nbvplan.runs.select import SelectOptions

PLAN_DEFAULTS = PlanOptions()
SELECT_DEFAULTS = SelectOptions()
COVERAGE_DEFAULTS = CoverageOptions()
EVOLUTION_DEFAULTS = EvolutionConfig()
PLAN_OPTION_NAMES = {"x_m": "--area", "y_m": "--area", "z_m": "--z-range",
                     "clearance_m": "--floor-clearance",
                     "pitch_deg": "--pitch-range", "area_m": "--area", "cell_m": "--cell",
                     "p_view": "--p-view"}
"""Configuration fields whose option is not named after the field (see option_name)."""
_MAX_AGL = f"{PLAN_DEFAULTS.max_agl_m:g}"
_RADIUS = altitude.DEFAULT_CLEARANCE_RADIUS_M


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
    camera: PresetOption = None,
    camera_model: CameraModelOption = None,
    origin: OriginOption = None,
    crs: CrsOption = None,
    offset: OffsetOption = None,
    segments: SegmentsOption = None,
    search_area: SearchAreaOption = None,
    cell: CellOption = PLAN_DEFAULTS.ground_cells.cell_m,
    p_view: PViewOption = PLAN_DEFAULTS.ground_cells.p_view,
    prior: PriorOption = PLAN_DEFAULTS.prior.prior,
    prior_rings: PriorRingsOption = None,
    prior_discount: PriorDiscountOption = PriorDiscountKind[PLAN_DEFAULTS.prior.discount],
    views: Annotated[int, typer.Option("--views", help="How many next best views to "
                                                       "plan.")] = PLAN_DEFAULTS.views,
    fitness: Annotated[Fitness, typer.Option(
        "--fitness", help="visibility = J_v (paper eq. 4), geometry = J_d.")
    ] = Fitness[PLAN_DEFAULTS.fitness],
    area: Annotated[str | None, typer.Option(
        "--area", help="X0,Y0,X1,Y1: camera x/y bounds in metres (default: the search area's "
        "bounding box, else the mesh footprint, grown by --margin).")] = None,
    margin: Annotated[float, typer.Option(
        "--margin", help="Metres the default x/y bounds extend beyond the search area (else "
        "the mesh footprint), so views can look in from outside.")] = PLAN_DEFAULTS.margin_m,
    z_range: Annotated[str | None, typer.Option(
        "--z-range", help="ZMIN,ZMAX: a fixed camera altitude band, z in the mesh frame "
        "(default: terrain-following, see --agl-range).")] = None,
    agl_range: Annotated[str | None, typer.Option(
        "--agl-range", help="MIN,MAX: camera height above the ground beneath it, metres (the "
        "mesh's lowest surface, or the --ground model). Default: terrain-following and safe, "
        "from --floor-clearance above the highest surface (canopy included) within "
        f"{_RADIUS:g} m of the camera up to 20 m higher, never more than --max-agl "
        f"({_MAX_AGL} m) above the ground.")] = None,
    clearance: Annotated[float, typer.Option(
        "--floor-clearance", "--clearance", help="Metres the default band's floor stands above "
        f"the highest surface within {_RADIUS:g} m of the camera (a height; export's "
        "--min-distance is the exact distance a flight keeps from every face).")
    ] = PLAN_DEFAULTS.clearance_m,
    max_agl: Annotated[float, typer.Option(
        "--max-agl", help="Above-ground limit, metres: no default view flies higher above the "
        "ground beneath it, and --agl-range may not reach above it.")
    ] = PLAN_DEFAULTS.max_agl_m,
    unknown_clearance: Annotated[float | None, typer.Option(
        "--unknown-clearance", help="Let views stand over ground the mesh does not cover, at "
        "least this many metres above the highest surface within "
        f"{known_space.DEFAULT_UNKNOWN_RADIUS_M:g} m of the mesh's nearest covered cell "
        "(default: never over it, whatever --area or --margin allow).", show_default=False)
    ] = PLAN_DEFAULTS.unknown_clearance_m,
    column_clearance: ColumnClearanceOption = PLAN_DEFAULTS.column_clearance_m,
    pitch_range: Annotated[str, typer.Option(
        "--pitch-range", help="MIN,MAX gimbal pitch in degrees (-90 = nadir).")
    ] = ",".join(f"{v:g}" for v in PLAN_DEFAULTS.pitch_range_deg),
    population: Annotated[int, typer.Option("--population", help="EA population size.")
                          ] = EVOLUTION_DEFAULTS.population,
    generations: Annotated[int, typer.Option("--generations", help="EA generations.")
                           ] = EVOLUTION_DEFAULTS.generations,
    roi: Annotated[Roi, typer.Option("--roi", help="Vertices the fitness counts: all, or "
                                     "ground (where people lie).")] = Roi[PLAN_DEFAULTS.roi],
    ground: GroundOption = PLAN_DEFAULTS.model.ground,
    canopy: CanopyOption = Canopy[PLAN_DEFAULTS.model.canopy],
    max_gsd: MaxGsdOption = PLAN_DEFAULTS.max_gsd_cm,
    threads: ThreadsOption = None,
    exact: ExactOption = False,
    search_vertices: Annotated[int, typer.Option(
        "--search-vertices", help="Vertices the default search scores candidates on; 0 = "
        "every vertex (about 1.6x slower on the default forest, nearer --exact where large "
        "dense crowns make the sample noisy).")] = PLAN_DEFAULTS.search_vertices,
    table_grid: Annotated[int | None, typer.Option(
        "--table-grid", help="Direction bins per side of the default search's depth table. "
        "Default: 32 where the pose box reaches below the mesh's surface (among the crowns, "
        "32 halves the estimate's error for about 1.4x the time), else 16.",
        show_default=False)] = PLAN_DEFAULTS.table_grid,
    robust: RobustOption = None,
    robust_copies: RobustCopiesOption = PLAN_DEFAULTS.robust_copies,
    resume: ResumeOption = False,
    seed: Annotated[int, typer.Option("--seed", help="Random seed; the same seed gives the "
                                                     "same plan.")] = PLAN_DEFAULTS.seed,
) -> None:
    """Plan next best views with the evolutionary search.

    Writes plan.json (and checkpoint.json) after every view, so an interrupted run keeps what
    it planned and goes on with --resume; with --segments, segments.csv, segments.json and
    segments_map.png at the end. Example:
    nbvplan plan scene.ply --cameras cameras.json --views 20 --out plan/
    """
    from nbvplan.runs.plan import run_plan

    with option_errors(PLAN_OPTION_NAMES):
        evolution = EvolutionConfig(population=population, generations=generations)
        options = PlanOptions(
            views=views, fitness=fitness.value, area_m=parse_numbers(area, 4, "--area"),
            margin_m=margin, z_range_m=parse_numbers(z_range, 2, "--z-range"),
            agl_range_m=parse_numbers(agl_range, 2, "--agl-range"), clearance_m=clearance,
            max_agl_m=max_agl, unknown_clearance_m=unknown_clearance,
            column_clearance_m=column_clearance,
            pitch_range_deg=parse_numbers(pitch_range, 2, "--pitch-range"), roi=roi.value,
            model=scene_model(ground, canopy), evolution=evolution, exact=exact,
            search_vertices=search_vertices, table_grid=table_grid, n_threads=threads,
            seed=seed, segments=segments, search_area=search_area_options(search_area),
            camera=camera, max_gsd_cm=max_gsd,
            ground_cells=GroundOptions(cell_m=cell, p_view=p_view),
            prior=prior_options(prior, prior_rings, prior_discount),
            robust=parse_numbers(robust, 2, "--robust"), robust_copies=robust_copies)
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
        rule = ("none may" if options.unknown_clearance_m is None else
                f"allowed {options.unknown_clearance_m:g} m above the highest surface near it")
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
    segments: SegmentsOption = None,
    search_area: SearchAreaOption = None,
    cell: CellOption = SELECT_DEFAULTS.ground_cells.cell_m,
    p_view: PViewOption = SELECT_DEFAULTS.ground_cells.p_view,
    prior: PriorOption = SELECT_DEFAULTS.prior.prior,
    prior_rings: PriorRingsOption = None,
    prior_discount: PriorDiscountOption = PriorDiscountKind[PLAN_DEFAULTS.prior.discount],
    views: Annotated[int, typer.Option("--views", help="How many candidates to pick.")
                     ] = SELECT_DEFAULTS.views,
    fitness: Annotated[Fitness, typer.Option("--fitness", help="visibility = J_v, geometry "
                                             "= J_d.")] = Fitness[SELECT_DEFAULTS.fitness],
    roi: Annotated[Roi, typer.Option("--roi", help="Vertices the fitness counts.")
                   ] = Roi[SELECT_DEFAULTS.roi],
    ground: GroundOption = SELECT_DEFAULTS.model.ground,
    canopy: CanopyOption = Canopy[SELECT_DEFAULTS.model.canopy],
    max_gsd: MaxGsdOption = SELECT_DEFAULTS.max_gsd_cm,
    threads: ThreadsOption = None,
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
        options = SelectOptions(views=views, fitness=fitness.value, roi=roi.value,
                                model=scene_model(ground, canopy), n_threads=threads,
                                segments=segments, max_gsd_cm=max_gsd,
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
    cell: CellOption = COVERAGE_DEFAULTS.ground.cell_m,
    p_view: PViewOption = COVERAGE_DEFAULTS.ground.p_view,
    ground: GroundOption = COVERAGE_DEFAULTS.model.ground,
    canopy: CanopyOption = Canopy[COVERAGE_DEFAULTS.model.canopy],
    max_gsd: MaxGsdOption = COVERAGE_DEFAULTS.max_gsd_cm,
    threads: ThreadsOption = None,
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
                                  n_threads=threads, max_gsd_cm=max_gsd,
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
