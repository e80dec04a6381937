"""The ``nbvplan`` command line: parses, calls the core, writes files, prints.

Every command checks all of its input before it computes anything and writes its outputs only
at the end, each atomically, so bad input or Ctrl-C never leaves a half-written file. Bad input
is one line on stderr naming the file (or option) and the field, and exit code 2.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import typer
from rich.table import Table

from nbvplan.cli.app import app
from nbvplan.cli.common import (
    CAMERA_MODEL_OPTION,
    CAMERAS_HELP,
    EXACT_OPTION,
    MESH_HELP,
    ORIGIN_OPTION,
    RESUME_OPTION,
    Fitness,
    Roi,
    check_positive,
    check_seed,
    console,
    handles_input_errors,
    out_console,
    parse_numbers,
    parse_origin,
    progress_bars,
    read_camera_source,
    summary_table,
)
from nbvplan.errors import InputError
from nbvplan.io.atomic import ensure_writable_dir


def load_inputs(mesh: Path, cameras: Path, camera_model: str | None = None,
                origin: str | None = None):
    """Mesh and cameras (any source :func:`read_camera_source` reads), validated (both raise
    InputError naming the file), and the frame geotagged photos go in: ENU about ``--origin``
    when given, else the mesh's own geo-reference (an OpenDroneMap project's UTM grid), else
    the cameras' first photo."""
    from nbvplan.io.camera_sources import mesh_georeference
    from nbvplan.io.mesh import load_scene

    geo_origin = parse_origin(origin)
    photo_frame = None if geo_origin is not None else mesh_georeference(mesh)
    camera_file = read_camera_source(cameras, camera_model, origin=geo_origin,
                                     photo_frame=photo_frame)
    scene = load_scene(mesh)
    return scene, camera_file, photo_frame


def placed_records(camera_file):
    """The records of cameras already flown or planned (candidates are not placed)."""
    return [r for r in camera_file.cameras if r.role in ("initial", "planned")]


@app.command()
@handles_input_errors
def plan(
    mesh: Path = typer.Argument(..., help=MESH_HELP),
    cameras: Path = typer.Option(..., "--cameras", help=CAMERAS_HELP),
    camera_model: str = CAMERA_MODEL_OPTION,
    origin: str = ORIGIN_OPTION,
    out: Path = typer.Option(..., "--out", help="Output folder (created if needed)."),
    views: int = typer.Option(20, "--views", help="How many next best views to plan."),
    fitness: Fitness = typer.Option(Fitness.visibility, "--fitness",
                                    help="visibility = J_v (paper eq. 4), geometry = J_d."),
    area: str = typer.Option(None, "--area", help="X0,Y0,X1,Y1: camera x/y bounds in metres "
                             "(default: the mesh footprint grown by --margin)."),
    margin: float = typer.Option(15.0, "--margin", help="Metres the default x/y bounds extend "
                                 "beyond the mesh footprint, so views can look in from outside."),
    z_range: str = typer.Option(None, "--z-range", help="ZMIN,ZMAX: camera altitude band in "
                                "the mesh frame (default: 5 to 25 m above the mesh's top)."),
    pitch_range: str = typer.Option("-90,-20", "--pitch-range",
                                    help="MIN,MAX gimbal pitch in degrees (-90 = nadir)."),
    population: int = typer.Option(50, "--population", help="EA population size."),
    generations: int = typer.Option(20, "--generations", help="EA generations."),
    roi: Roi = typer.Option(Roi.all, "--roi", help="Vertices the fitness counts: all, or "
                            "ground (where people lie)."),
    threads: int = typer.Option(None, "--threads", help="Threads (default: all cores)."),
    exact: bool = EXACT_OPTION,
    resume: bool = RESUME_OPTION,
    seed: int = typer.Option(0, "--seed", help="Random seed; the same seed gives the same plan."),
) -> None:
    """Plan next best views with the evolutionary search.

    Writes plan.json (and checkpoint.json) after every view, so an interrupted run keeps what
    it planned and goes on with --resume. Example:
    nbvplan plan scene.ply --cameras cameras.json --views 20 --out plan/
    """
    from nbvplan.io.checkpoint import input_fingerprint
    from nbvplan.optimize import EvolutionConfig, SearchBounds
    from nbvplan.planner import PlannerConfig, default_bounds, plan_views

    check_seed(seed)
    check_positive(views, "--views")
    check_positive(population, "--population", 2)
    check_positive(generations, "--generations", 0)
    if threads is not None:
        check_positive(threads, "--threads")
    area_m = parse_numbers(area, 4, "--area")
    z_m = parse_numbers(z_range, 2, "--z-range")
    pitch = parse_numbers(pitch_range, 2, "--pitch-range")
    if not (math.isfinite(margin) and 0 <= margin <= 1e4):
        raise InputError("--margin", "", f"must be a number in [0, 10000] m, got {margin}")
    # The ranges themselves are checked before anything is loaded.
    SearchBounds(x_m=area_m[0::2] if area_m else (0, 1), y_m=area_m[1::2] if area_m else (0, 1),
                 z_m=z_m or (0, 1), pitch_deg=pitch)
    config = PlannerConfig(fitness=fitness.value, n_threads=threads, exact=exact,
                           evolution=EvolutionConfig(population=population,
                                                     generations=generations))
    fingerprint = input_fingerprint("plan", [mesh, cameras], {
        "views": views, "fitness": fitness.value, "area": area_m, "margin": margin,
        "z_range": z_m, "pitch_range": pitch, "population": population,
        "generations": generations, "roi": roi.value, "exact": exact, "seed": seed,
        "camera_model": camera_model, "origin": origin})
    scene, camera_file, _ = load_inputs(mesh, cameras, camera_model, origin)
    out_dir = ensure_writable_dir(out)
    placed = placed_records(camera_file)
    bounds = default_bounds(scene, area_m, z_m, pitch, margin_m=margin)
    first_step = 1 + max((r.step or 0 for r in placed if r.role == "planned"), default=0)
    names = free_view_names({r.camera.name for r in camera_file.cameras}, first_step, views)
    rng = np.random.default_rng(seed)
    done = resume_views(out_dir, "plan", fingerprint, rng, names) if resume else []
    progress_file = PlanProgress(out_dir, "plan", fingerprint, camera_file, placed, done, views,
                                 rng)

    with progress_bars() as progress:
        view_task = progress.add_task("views", total=views, info="")
        gen_task = progress.add_task("  generations", total=generations + 1, info="")

        def on_generation(step: int, stats) -> None:
            if stats.generation == 0:
                progress.reset(gen_task, total=generations + 1)
            progress.update(gen_task, advance=1, info=f"max {stats.max_fitness:.4g}")

        def on_view(view) -> None:
            progress_file.save(view)
            progress.update(view_task, advance=1, info=f"last fitness {view.fitness:.4g}")

        progress.update(view_task, advance=len(done))
        result = plan_views(scene, [r.camera for r in placed], camera_file.intrinsics, views,
                            bounds, rng, config, roi=roi.value, on_view=on_view,
                            on_generation=on_generation, first_step=first_step,
                            view_names=names, done=done)

    write_plan_outputs(out_dir, result, camera_file, placed)
    out_console.print(summary_table(result, f"{views} views, {fitness.value} fitness"))
    out_console.print(f"search: {result.search}; ROI vertices: {result.n_roi_vertices}; "
                      f"seen by the initial cameras: "
                      f"{result.initial_seen}; after planning: "
                      f"{result.initial_seen + sum(v.n_newly_seen for v in result.views)}")
    out_console.print(f"wrote {out_dir / 'plan.json'} and {out_dir / 'convergence.png'}")


def free_view_names(taken: set[str], first_step: int, views: int) -> list[str]:
    """``nbv_NN`` for each new step, with a suffix where a camera already has that name."""
    names = []
    for step in range(first_step, first_step + views):
        name, k = f"nbv_{step:02d}", 1
        while name in taken:
            name, k = f"nbv_{step:02d}_{k}", k + 1
        taken.add(name)
        names.append(name)
    return names


class PlanProgress:
    """What ``plan`` and ``select`` keep on disk as they go: ``plan.json`` with the views so
    far and ``checkpoint.json`` with their names (and the random generator's state), both
    rewritten atomically after every view, so ``--resume`` can go on from them."""

    def __init__(self, out_dir: Path, command: str, fingerprint: str, camera_file, placed,
                 done, total: int, rng=None):
        self.out_dir, self.command, self.fingerprint = out_dir, command, fingerprint
        self.camera_file, self.placed = camera_file, placed
        self.finished = list(done)
        self.total = total
        self.rng = rng

    def save(self, view) -> None:
        from nbvplan.io.cameras import write_camera_file
        from nbvplan.io.checkpoint import rng_state, write_checkpoint
        from nbvplan.io.plan_file import plan_camera_file

        self.finished.append(view)
        write_camera_file(self.out_dir / "plan.json", plan_camera_file(
            self.finished, self.camera_file.intrinsics, self.placed, self.camera_file.origin))
        state = {"views": [v.camera.name for v in self.finished]}
        if self.rng is not None:
            state["rng"] = rng_state(self.rng)
        write_checkpoint(self.out_dir, self.command, self.fingerprint, state,
                         complete=len(self.finished) == self.total)


def resume_views(out_dir: Path, command: str, fingerprint: str, rng, names: list[str]):
    """The views an interrupted run in ``out_dir`` finished, with ``rng`` put back into the
    state it had after the last of them (``rng`` None: brute force draws nothing)."""
    from nbvplan.io.cameras import read_camera_file
    from nbvplan.io.checkpoint import CHECKPOINT_NAME, read_checkpoint, restore_rng
    from nbvplan.io.plan_file import planned_view

    state = read_checkpoint(out_dir, command, fingerprint)
    source = str(out_dir / CHECKPOINT_NAME)
    done_names = state.get("views")
    if not isinstance(done_names, list) or not all(isinstance(n, str) for n in done_names):
        raise InputError(source, "state.views", "must be a list of view names")
    if command == "plan" and done_names != names[:len(done_names)]:
        raise InputError(source, "state.views", "does not match the views this run plans")
    if rng is not None:
        restore_rng(rng, state.get("rng"), source)
    if not done_names:
        return []
    plan_path = out_dir / "plan.json"
    by_name = {r.camera.name: r for r in read_camera_file(plan_path).cameras}
    missing = [n for n in done_names if n not in by_name]
    if missing:
        raise InputError(str(plan_path), "cameras", f"lacks the checkpoint's views "
                         f"{', '.join(missing)}; run without --resume to start over")
    return [planned_view(by_name[n], str(plan_path)) for n in done_names]


def write_plan_outputs(out_dir: Path, result, camera_file, placed) -> None:
    from nbvplan.io.cameras import write_camera_file
    from nbvplan.io.plan_file import plan_camera_file
    from nbvplan.report.figures import convergence_figure, representative_steps

    write_camera_file(out_dir / "plan.json",
                      plan_camera_file(result.views, camera_file.intrinsics, placed,
                                       camera_file.origin))
    if result.views and result.views[0].history:
        by_step = {view.step: view for view in result.views}
        steps = [result.views[i - 1].step for i in representative_steps(len(result.views))]
        convergence_figure({s: [(g.max_fitness, g.mean_fitness) for g in by_step[s].history]
                            for s in steps}, out_dir / "convergence.png",
                           title=f"EA convergence ({result.fitness} fitness)")


@app.command()
@handles_input_errors
def select(
    mesh: Path = typer.Argument(..., help=MESH_HELP),
    cameras: Path = typer.Option(..., "--cameras", help=CAMERAS_HELP),
    camera_model: str = CAMERA_MODEL_OPTION,
    candidates: Path = typer.Option(..., "--candidates",
                                    help="The candidate cameras: a folder of photos already "
                                    "taken, or any camera source --cameras takes."),
    origin: str = ORIGIN_OPTION,
    out: Path = typer.Option(..., "--out", help="Output folder (created if needed)."),
    views: int = typer.Option(20, "--views", help="How many candidates to pick."),
    fitness: Fitness = typer.Option(Fitness.visibility, "--fitness"),
    roi: Roi = typer.Option(Roi.all, "--roi"),
    threads: int = typer.Option(None, "--threads", help="Threads (default: all cores)."),
    resume: bool = RESUME_OPTION,
    seed: int = typer.Option(0, "--seed", help="Unused by brute force; accepted for symmetry."),
) -> None:
    """Pick the best of a finite set of candidate cameras, greedily (brute force).

    Writes plan.json (and checkpoint.json) after every pick; --resume goes on after an
    interruption. Example:
    nbvplan select scene.ply --cameras initial.json --candidates photos.json --out sel/
    """
    import dataclasses

    from nbvplan.io.checkpoint import input_fingerprint
    from nbvplan.io.plan_file import write_ranking_csv
    from nbvplan.planner import PlannerConfig, select_views

    check_seed(seed)
    check_positive(views, "--views")
    if threads is not None:
        check_positive(threads, "--threads")
    scene, camera_file, photo_frame = load_inputs(mesh, cameras, camera_model, origin)
    # Geotagged candidates go into the frame of the cameras already placed.
    candidate_file = read_camera_source(candidates, camera_model, role="candidate",
                                        origin=parse_origin(origin) or camera_file.origin,
                                        photo_frame=photo_frame)
    out_dir = ensure_writable_dir(out)
    placed = placed_records(camera_file)
    placed_names = {r.camera.name for r in placed}
    # A candidate named like a placed camera is that photo again: it is placed already.
    pool = [r.camera for r in candidate_file.cameras if r.camera.name not in placed_names]
    if len(pool) < len(candidate_file.cameras):
        console.print(f"note: {len(candidate_file.cameras) - len(pool)} candidates share a name "
                      "with a placed camera and were left out")
    if not pool:
        raise InputError(str(candidates), "cameras", "every candidate is already placed")
    config = PlannerConfig(fitness=fitness.value, n_threads=threads)
    fingerprint = input_fingerprint("select", [mesh, cameras, candidates], {
        "views": views, "fitness": fitness.value, "roi": roi.value,
        "camera_model": camera_model, "origin": origin})
    done = []
    if resume:
        index_of = {camera.name: i for i, camera in enumerate(pool)}
        done = [dataclasses.replace(view, candidate_index=index_of.get(view.camera.name))
                for view in resume_views(out_dir, "select", fingerprint, None, [])]
    progress_file = PlanProgress(out_dir, "select", fingerprint, camera_file, placed, done,
                                 min(views, len(pool)))

    def on_view(view) -> None:
        progress_file.save(view)
        progress.update(task, advance=1, info=view.camera.name)

    with progress_bars() as progress:
        task = progress.add_task("views", total=min(views, len(pool)), info="")
        progress.update(task, advance=len(done))
        result = select_views(scene, [r.camera for r in placed], pool, views, config,
                              roi=roi.value, on_view=on_view, done=done)
    write_plan_outputs(out_dir, result, camera_file, placed)
    write_ranking_csv(out_dir / "ranking.csv", result)
    shares = write_selection_coverage(out_dir, scene, result, threads)
    out_console.print(summary_table(result, f"{len(result.views)} of {len(pool)} candidates"))
    out_console.print(f"vertices seen: {100 * shares[0]:.1f} % by the initial cameras, "
                      f"{100 * shares[1]:.1f} % with the selected photos")
    out_console.print(f"wrote plan.json, ranking.csv, coverage_initial.ply, "
                      f"coverage_selected.ply and coverage.png in {out_dir}")


def write_selection_coverage(out_dir: Path, scene, result, threads) -> tuple[float, float]:
    """Coverage of the initial cameras and of initial + selected: a coloured PLY of each and
    the two top-down pictures side by side; returns the share of vertices each sees."""
    from nbvplan.io.mesh import coverage_colors, write_ply
    from nbvplan.planner import view_counts
    from nbvplan.report.figures import coverage_figure

    before = view_counts(scene, result.initial, n_threads=threads)
    after = before + view_counts(scene, [v.camera for v in result.views], n_threads=threads)
    scale = max(int(after.max()), 1)
    for name, counts in (("coverage_initial.ply", before), ("coverage_selected.ply", after)):
        write_ply(out_dir / name, scene.vertices_m, scene.faces, face_labels=scene.face_labels,
                  vertex_colors=coverage_colors(counts, scale),
                  vertex_scalars={"camera_count": counts.astype(np.float32)})
    coverage_figure(scene.vertices_m, scene.faces,
                    {"initial": before, "initial + selected": after}, out_dir / "coverage.png")
    return float(np.mean(before > 0)), float(np.mean(after > 0))


@app.command()
@handles_input_errors
def coverage(
    mesh: Path = typer.Argument(..., help=MESH_HELP),
    cameras: Path = typer.Option(..., "--cameras", help=CAMERAS_HELP),
    camera_model: str = CAMERA_MODEL_OPTION,
    out: Path = typer.Option(..., "--out", help="Output PLY with per-vertex camera counts."),
    threads: int = typer.Option(None, "--threads", help="Threads (default: all cores)."),
    seed: int = typer.Option(0, "--seed", help="Unused (coverage is deterministic)."),
) -> None:
    """Count, per mesh vertex, the cameras that see it; write a coloured PLY.

    Example: nbvplan coverage scene.ply --cameras plan/plan.json --out coverage.ply
    """
    from nbvplan.io.mesh import coverage_colors, write_ply
    from nbvplan.planner import coverage_shares, view_counts

    check_seed(seed)
    if threads is not None:
        check_positive(threads, "--threads")
    if out.suffix.lower() != ".ply":
        raise InputError(str(out), "--out", "coverage is written as a .ply file")
    scene, camera_file, _ = load_inputs(mesh, cameras, camera_model)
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


def parse_methods(text: str) -> tuple[str, ...]:
    from nbvplan.sim.study import ALL_METHODS

    methods = tuple(m.strip() for m in text.split(",") if m.strip())
    unknown = [m for m in methods if m not in ALL_METHODS]
    if not methods or unknown:
        raise InputError("--fitness", "", f"unknown method {', '.join(unknown) or '(none)'}; "
                         f"choose from {', '.join(ALL_METHODS)}")
    return methods


@app.command()
@handles_input_errors
def forest(
    out: Path = typer.Option(..., "--out", help="Output folder (created if needed)."),
    seed: int = typer.Option(0, "--seed", help="Forest seed; the same seed, the same forest."),
    targets: int = typer.Option(100, "--targets", help="Hidden people under the crowns."),
    trees_per_ha: float = typer.Option(None, "--trees-per-ha", help="Tree density "
                                       "(default: the calibrated forest's)."),
    relief: float = typer.Option(0.0, "--relief", help="Terrain relief amplitude in metres."),
    altitude: float = typer.Option(None, "--altitude", help="Altitude of the 6 x 6 nadir grid "
                                   "above ground, metres."),
) -> None:
    """Generate a random forest with hidden targets and its 36 initial nadir cameras.

    Writes scene.ply (no targets), targets.ply, targets.json, cameras.json, top.png and
    oblique.png. Example: nbvplan forest --seed 1 --out forest1/
    """
    import dataclasses

    from nbvplan.camera import Camera
    from nbvplan.io.cameras import CameraFile, CameraRecord, write_camera_file
    from nbvplan.io.forest_files import write_forest, write_png
    from nbvplan.sim.forest import (
        DEFAULT_NADIR_ALTITUDE_M,
        ForestConfig,
        default_intrinsics,
        generate_forest,
        initial_nadir_cameras,
    )
    from nbvplan.sim.render import render

    check_seed(seed)
    changes = {"n_targets": targets, "terrain_relief_m": relief}
    if trees_per_ha is not None:
        changes["trees_per_hectare"] = trees_per_ha
    config = _with_option_names(lambda: dataclasses.replace(ForestConfig(), **changes))
    altitude = DEFAULT_NADIR_ALTITUDE_M if altitude is None else altitude
    out_dir = ensure_writable_dir(out)
    generated = _with_option_names(lambda: generate_forest(config, np.random.default_rng(seed)))
    intrinsics = default_intrinsics()
    initial = _with_option_names(lambda: initial_nadir_cameras(generated, intrinsics, altitude))
    written = write_forest(out_dir, generated, seed)
    write_camera_file(out_dir / "cameras.json", CameraFile(
        intrinsics=intrinsics, cameras=tuple(CameraRecord(c, "initial") for c in initial)))
    x0, y0, x1, y1 = generated.area_m
    centre = ((x0 + x1) / 2, (y0 + y1) / 2)
    top_height = float(generated.scene.bounds_m[1, 2])
    views = {"top.png": Camera((centre[0], centre[1], top_height + 1.2 * (x1 - x0)), -90, 0,
                               intrinsics.scaled(1.5)),
             "oblique.png": Camera((centre[0], y0 - 0.8 * (y1 - y0), top_height + 0.6 * (x1 - x0)),
                                   -35, 0, intrinsics.scaled(1.5))}
    scene = generated.scene_with_targets()
    for name, camera in views.items():
        write_png(out_dir / name, render(scene, camera, generated.face_target_ids()).rgb)
    out_console.print(f"forest: {generated.scene.n_faces} faces, {len(generated.trees)} trees, "
                      f"{len(generated.targets)} targets; wrote "
                      f"{', '.join(p.name for p in written)}, cameras.json, top.png, oblique.png "
                      f"in {out_dir}")


def _with_option_names(build):
    """Run ``build``; report a config field error against the command-line option."""
    option_of = {"n_targets": "--targets", "terrain_relief_m": "--relief",
                 "trees_per_hectare": "--trees-per-ha", "altitude_m": "--altitude"}
    try:
        return build()
    except InputError as error:
        if error.source:
            raise
        raise InputError(option_of.get(error.field, error.field), "", error.message) from None


@app.command("render")
@handles_input_errors
def render_views(
    mesh: Path = typer.Argument(..., help=MESH_HELP),
    cameras: Path = typer.Option(..., "--cameras", help=CAMERAS_HELP),
    out: Path = typer.Option(..., "--out", help="Output folder for one PNG per camera."),
    names: str = typer.Option(None, "--names", help="Comma-separated camera names "
                              "(default: the planned cameras, else all)."),
    targets: Path = typer.Option(None, "--targets", help="Targets mesh (targets.ply) to show."),
    scale: float = typer.Option(1.0, "--scale", help="Resolution relative to the camera's."),
    camera_model: str = CAMERA_MODEL_OPTION,
    seed: int = typer.Option(0, "--seed", help="Unused (rendering is deterministic)."),
) -> None:
    """Render chosen cameras of a plan as shaded PNGs (ground brown, foliage green, targets red).

    Example: nbvplan render forest/scene.ply --cameras plan/plan.json --targets forest/targets.ply
    --out renders/
    """
    from nbvplan.camera import Camera
    from nbvplan.io.forest_files import load_scene_with_targets, write_png
    from nbvplan.sim.render import render

    check_seed(seed)
    if not (math.isfinite(scale) and 0 < scale <= 8):
        raise InputError("--scale", "", f"must be in (0, 8], got {scale}")
    camera_file = read_camera_source(cameras, camera_model)
    records = list(camera_file.cameras)
    if names:
        wanted = [n.strip() for n in names.split(",") if n.strip()]
        by_name = {r.camera.name: r for r in records}
        missing = [n for n in wanted if n not in by_name]
        if missing:
            raise InputError(str(cameras), "--names", f"no camera named {', '.join(missing)}")
        records = [by_name[n] for n in wanted]
    elif any(r.role == "planned" for r in records):
        records = [r for r in records if r.role == "planned"]
    scene = load_scene_with_targets(mesh, targets)
    out_dir = ensure_writable_dir(out)
    used_stems: set[str] = set()
    with progress_bars() as progress:
        task = progress.add_task("renders", total=len(records), info="")
        for record in records:
            original = record.camera
            camera = Camera(original.position_m, original.pitch_deg, original.yaw_deg,
                            original.intrinsics.scaled(scale), original.name)
            stem = _file_stem(camera.name)
            while stem in used_stems:  # two names that map to one file name
                stem += "_"
            used_stems.add(stem)
            write_png(out_dir / f"{stem}.png", render(scene, camera).rgb)
            progress.update(task, advance=1, info=camera.name)
    out_console.print(f"wrote {len(records)} renders to {out_dir}")


def _file_stem(name: str) -> str:
    """A camera name as a safe file name."""
    stem = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name).strip(".")
    return stem or "camera"


@app.command()
@handles_input_errors
def simulate(
    out: Path = typer.Option(..., "--out", help="Output folder (created if needed)."),
    runs: int = typer.Option(18, "--runs", help="Independent random forests."),
    views: int = typer.Option(20, "--views", help="Views added per method and forest."),
    fitness: str = typer.Option("visibility,geometry,ground-visibility,random,nadir,oblique-grid",
                                "--fitness", help="Comma-separated methods: visibility, "
                                "geometry, ground-visibility (J_v on the ground only) and the "
                                "baselines random, nadir, oblique-grid."),
    population: int = typer.Option(50, "--population", help="EA population size."),
    generations: int = typer.Option(20, "--generations", help="EA generations."),
    jobs: int = typer.Option(None, "--jobs", help="Parallel runs (default: all cores)."),
    scheduler: str = typer.Option(None, "--scheduler", help="Dask scheduler address, e.g. "
                                  "tcp://host:8786 (needs nbvplan[cluster])."),
    exact: bool = EXACT_OPTION,
    resume: bool = RESUME_OPTION,
    seed: int = typer.Option(0, "--seed", help="Study seed (forests and searches)."),
) -> None:
    """Run the paper's simulated study: planned views against baselines on random forests.

    Writes results.json, summary.md and the figures; results.json after every finished run,
    so --resume goes on with the runs not finished. Example:
    nbvplan simulate --runs 18 --views 20 --fitness visibility,geometry --out study/
    """
    config = _study_config(runs, views, fitness, population, generations, seed, exact)
    if jobs is not None:
        check_positive(jobs, "--jobs")
    out_dir = ensure_writable_dir(out)
    command = "nbvplan simulate " + " ".join(a for a in sys.argv[2:] if a != "--resume") \
        if len(sys.argv) > 2 else None
    _run_and_write_study(out_dir, config, jobs, scheduler, command, resume)


def _study_config(runs, views, fitness, population, generations, seed, exact):
    from nbvplan.optimize import EvolutionConfig
    from nbvplan.sim.study import StudyConfig

    check_positive(runs, "--runs")
    check_positive(views, "--views")
    check_positive(population, "--population", 2)
    check_positive(generations, "--generations", 0)
    check_seed(seed)
    return StudyConfig(runs=runs, views=views, methods=parse_methods(fitness), seed=seed,
                       exact=exact,
                       evolution=EvolutionConfig(population=population,
                                                 generations=generations))


def _run_and_write_study(out_dir: Path, config, jobs, scheduler, command,
                         resume: bool = False) -> None:
    import time

    from nbvplan.io.atomic import write_text_atomic
    from nbvplan.io.study_file import read_results_json, summary_markdown, write_results_json
    from nbvplan.report.study import write_study_figures
    from nbvplan.sim.study import make_forest, run_study

    start = time.perf_counter()
    finished = read_results_json(out_dir / "results.json", config) if resume else []
    todo = sorted(set(range(config.runs)) - {r.run for r in finished})

    def on_run(result) -> None:
        # Every finished run is on disk at once: an interrupted study keeps what it measured.
        finished.append(result)
        finished.sort(key=lambda r: r.run)
        write_results_json(out_dir / "results.json", config, finished, None)
        write_text_atomic(out_dir / "summary.md", summary_markdown(config, finished, None,
                                                                   command))
        progress.update(task, advance=1, info=f"run {result.run}: {result.seconds:.0f} s")
        if not console.is_terminal:
            console.print(f"run {result.run} finished in {result.seconds:.0f} s "
                          f"({len(finished)} of {config.runs})")

    with progress_bars() as progress:
        task = progress.add_task("runs", total=config.runs, info="")
        progress.update(task, advance=config.runs - len(todo))
        run_study(config, jobs=jobs, scheduler=scheduler, runs=todo, on_run=on_run)
    results = finished
    wall_s = time.perf_counter() - start
    write_results_json(out_dir / "results.json", config, results, wall_s)
    summary = summary_markdown(config, results, wall_s, command)
    write_text_atomic(out_dir / "summary.md", summary)
    figures = write_study_figures(out_dir, config, results, make_forest(config, results[0].run))
    out_console.print(summary)
    out_console.print(f"wrote results.json, summary.md and {len(figures)} figures in {out_dir}")


@app.command()
@handles_input_errors
def demo(
    out: Path = typer.Option(Path("demo-out"), "--out", help="Output folder."),
    views: int = typer.Option(20, "--views", help="Views planned per fitness."),
    exact: bool = EXACT_OPTION,
    seed: int = typer.Option(0, "--seed", help="Seed of the forest and the searches."),
) -> None:
    """One simulated forest, both fitness functions and the baselines: figures and summary.

    Takes a few minutes on 2 cores. Example: nbvplan demo --out demo-out/
    """
    config = _study_config(1, views, "visibility,geometry,random,nadir,oblique-grid", 50, 20,
                           seed, exact)
    out_dir = ensure_writable_dir(out)
    _run_and_write_study(out_dir, config, None, None, f"nbvplan demo --views {views} "
                         f"--seed {seed}" + (" --exact" if exact else ""))


# The command modules add their commands to the app as they are imported.
from nbvplan.cli import cameras, export, report  # noqa: E402, F401


def main() -> None:
    """Console-script entry point."""
    try:
        app()
    except InputError as error:  # raised outside a command (never expected; belt and braces)
        console.print(f"[bold red]error:[/] {error}", highlight=False)
        sys.exit(2)


if __name__ == "__main__":
    main()
