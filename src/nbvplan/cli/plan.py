"""``nbvplan plan``, ``select`` and ``coverage``: planning on a mesh from the cameras flown.

Each command parses its options into the options dataclass of its run
(:mod:`nbvplan.runs.plan`, :mod:`nbvplan.runs.select`), draws progress bars from the run's
callbacks and prints the summary; the run reads, computes and writes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.table import Table

from nbvplan.checks import check_integer
from nbvplan.cli.app import app
from nbvplan.cli.common import (
    CameraModelOption,
    CamerasOption,
    Canopy,
    CanopyOption,
    ExactOption,
    Fitness,
    GroundOption,
    LazyProgress,
    MeshArgument,
    OriginOption,
    OutFolderOption,
    ResumeOption,
    Roi,
    ThreadsOption,
    camera_source,
    console,
    handles_input_errors,
    option_errors,
    out_console,
    parse_numbers,
    scene_model,
    summary_table,
    warnings_as_lines,
)
from nbvplan.errors import InputError
from nbvplan.optimize import EvolutionConfig
from nbvplan.runs.plan import PlanListener, PlanOptions
from nbvplan.runs.select import SelectOptions

PLAN_DEFAULTS = PlanOptions()
SELECT_DEFAULTS = SelectOptions()
EVOLUTION_DEFAULTS = EvolutionConfig()
PLAN_OPTION_NAMES = {"x_m": "--area", "y_m": "--area", "z_m": "--z-range",
                     "pitch_deg": "--pitch-range", "area_m": "--area"}
"""Configuration fields whose option is not named after the field (see option_name)."""
_MAX_AGL = f"{PLAN_DEFAULTS.max_agl_m:g}"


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
    cameras: CamerasOption,
    out: OutFolderOption,
    camera_model: CameraModelOption = None,
    origin: OriginOption = None,
    views: Annotated[int, typer.Option("--views", help="How many next best views to "
                                                       "plan.")] = PLAN_DEFAULTS.views,
    fitness: Annotated[Fitness, typer.Option(
        "--fitness", help="visibility = J_v (paper eq. 4), geometry = J_d.")
    ] = Fitness[PLAN_DEFAULTS.fitness],
    area: Annotated[str | None, typer.Option(
        "--area", help="X0,Y0,X1,Y1: camera x/y bounds in metres (default: the mesh "
        "footprint grown by --margin).")] = None,
    margin: Annotated[float, typer.Option(
        "--margin", help="Metres the default x/y bounds extend beyond the mesh footprint, so "
        "views can look in from outside.")] = PLAN_DEFAULTS.margin_m,
    z_range: Annotated[str | None, typer.Option(
        "--z-range", help="ZMIN,ZMAX: a fixed camera altitude band, z in the mesh frame "
        "(default: terrain-following, see --agl-range).")] = None,
    agl_range: Annotated[str | None, typer.Option(
        "--agl-range", help="MIN,MAX: camera height above the ground beneath it, metres (the "
        "mesh's lowest surface, or the --ground model). Default: terrain-following and safe, "
        "from --clearance above the highest surface (canopy included) within 5 m of the "
        f"camera up to 20 m higher, never more than --max-agl ({_MAX_AGL} m) above the "
        "ground.")] = None,
    clearance: Annotated[float, typer.Option(
        "--clearance", help="Metres the default band starts above the highest surface within "
        "5 m of the camera.")] = PLAN_DEFAULTS.clearance_m,
    max_agl: Annotated[float, typer.Option(
        "--max-agl", help="Above-ground limit, metres: no default view flies higher above the "
        "ground beneath it, and --agl-range may not reach above it.")
    ] = PLAN_DEFAULTS.max_agl_m,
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
    threads: ThreadsOption = None,
    exact: ExactOption = False,
    search_vertices: Annotated[int, typer.Option(
        "--search-vertices", help="Vertices the default search scores candidates on; 0 = "
        "every vertex (about 1.6x slower on the default forest, nearer --exact where large "
        "dense crowns make the sample noisy).")] = PLAN_DEFAULTS.search_vertices,
    resume: ResumeOption = False,
    seed: Annotated[int, typer.Option("--seed", help="Random seed; the same seed gives the "
                                                     "same plan.")] = PLAN_DEFAULTS.seed,
) -> None:
    """Plan next best views with the evolutionary search.

    Writes plan.json (and checkpoint.json) after every view, so an interrupted run keeps what
    it planned and goes on with --resume. Example:
    nbvplan plan scene.ply --cameras cameras.json --views 20 --out plan/
    """
    from nbvplan.runs.plan import run_plan

    with option_errors(PLAN_OPTION_NAMES):
        evolution = EvolutionConfig(population=population, generations=generations)
        options = PlanOptions(
            views=views, fitness=fitness.value, area_m=parse_numbers(area, 4, "--area"),
            margin_m=margin, z_range_m=parse_numbers(z_range, 2, "--z-range"),
            agl_range_m=parse_numbers(agl_range, 2, "--agl-range"), clearance_m=clearance,
            max_agl_m=max_agl,
            pitch_range_deg=parse_numbers(pitch_range, 2, "--pitch-range"), roi=roi.value,
            model=scene_model(ground, canopy), evolution=evolution, exact=exact,
            search_vertices=search_vertices, n_threads=threads, seed=seed)
    source = camera_source(cameras, camera_model, origin)
    with LazyProgress() as progress, warnings_as_lines():
        run = run_plan(mesh, source, options, out, resume,
                       _ProgressListener(progress, generations))
    result = run.plan
    out_console.print(summary_table(result, f"{views} views, {fitness.value} fitness"))
    out_console.print(f"search: {result.search}; ROI vertices: {result.n_roi_vertices}; "
                      f"seen by the initial cameras: "
                      f"{result.initial_seen}; after planning: "
                      f"{result.initial_seen + sum(v.n_newly_seen for v in result.views)}")
    out_console.print(f"wrote {' and '.join(str(p) for p in run.written)}")


@app.command()
@handles_input_errors
def select(
    mesh: MeshArgument,
    cameras: CamerasOption,
    candidates: Annotated[Path, typer.Option(
        "--candidates", help="The candidate cameras: a folder of photos already taken, or any "
        "camera source --cameras takes.")],
    out: OutFolderOption,
    camera_model: CameraModelOption = None,
    origin: OriginOption = None,
    views: Annotated[int, typer.Option("--views", help="How many candidates to pick.")
                     ] = SELECT_DEFAULTS.views,
    fitness: Annotated[Fitness, typer.Option("--fitness", help="visibility = J_v, geometry "
                                             "= J_d.")] = Fitness[SELECT_DEFAULTS.fitness],
    roi: Annotated[Roi, typer.Option("--roi", help="Vertices the fitness counts.")
                   ] = Roi[SELECT_DEFAULTS.roi],
    ground: GroundOption = SELECT_DEFAULTS.model.ground,
    canopy: CanopyOption = Canopy[SELECT_DEFAULTS.model.canopy],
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

    with option_errors():
        check_integer("seed", seed, 0)
        options = SelectOptions(views=views, fitness=fitness.value, roi=roi.value,
                                model=scene_model(ground, canopy), n_threads=threads)
    placed = camera_source(cameras, camera_model, origin)
    pool = camera_source(candidates, camera_model, origin)
    with LazyProgress() as progress, warnings_as_lines():
        run = run_select(mesh, placed, pool, options, out, resume,
                         _ProgressListener(progress, None))
    if run.n_left_out:
        console.print(f"note: {run.n_left_out} candidates share a name with a placed camera "
                      "and were left out")
    out_console.print(summary_table(run.plan, f"{len(run.plan.views)} of {run.n_candidates} "
                                              "candidates"))
    out_console.print(f"vertices seen: {100 * run.seen_share_initial:.1f} % by the initial "
                      f"cameras, {100 * run.seen_share_selected:.1f} % with the selected photos")
    out_console.print(f"wrote {', '.join(p.name for p in run.written)} in {run.out_dir}")


@app.command()
@handles_input_errors
def coverage(
    mesh: MeshArgument,
    cameras: CamerasOption,
    out: Annotated[Path, typer.Option("--out", help="Output PLY with per-vertex camera "
                                                    "counts.")],
    camera_model: CameraModelOption = None,
    ground: GroundOption = "none",
    canopy: CanopyOption = Canopy.mesh,
    threads: ThreadsOption = None,
    seed: Annotated[int, typer.Option("--seed", help="Unused (coverage is "
                                                     "deterministic).")] = 0,
) -> None:
    """Count, per mesh vertex, the cameras that see it; write a coloured PLY (with --ground,
    of the mesh with the ground model under it).

    Example: nbvplan coverage scene.ply --cameras plan/plan.json --out coverage.ply
    """
    from nbvplan.coverage import coverage_colors, coverage_shares, view_counts
    from nbvplan.io.atomic import ensure_writable_dir
    from nbvplan.io.mesh import write_ply
    from nbvplan.runs.inputs import load_planning_inputs

    with option_errors():
        check_integer("seed", seed, 0)
        if threads is not None:
            check_integer("n_threads", threads, 1)
    model = scene_model(ground, canopy)
    if out.suffix.lower() != ".ply":
        raise InputError(str(out), "--out", "coverage is written as a .ply file")
    with warnings_as_lines():
        inputs = load_planning_inputs(mesh, camera_source(cameras, camera_model), model)
    scene, camera_file = inputs.scene, inputs.camera_file
    ensure_writable_dir(out.parent)
    counts = view_counts(scene, camera_file.all_cameras(), n_threads=threads)
    write_ply(out, scene.vertices_m, scene.faces, face_labels=scene.face_labels,
              vertex_colors=coverage_colors(counts),
              vertex_scalars={"camera_count": counts.astype(np.float32)})
    shares = coverage_shares(counts)
    table = Table(title=f"coverage of {scene.n_vertices} vertices by "
                        f"{len(camera_file.cameras)} cameras")
    for key in shares:
        table.add_column(f"seen by {key}", justify="right")
    table.add_row(*(f"{100 * v:.1f} %" for v in shares.values()))
    out_console.print(table)
    out_console.print(f"wrote {out}")
