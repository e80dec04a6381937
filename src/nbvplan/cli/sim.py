"""``nbvplan forest``, ``render``, ``simulate`` and ``demo``: the simulator and the study.

``simulate`` and ``demo`` parse their options into a :class:`~nbvplan.sim.study.StudyConfig`
(its planner template and pose box the plan's classes, in the core's units: ``--max-gsd``'s
centimetres become metres in :func:`nbvplan.cli.common.gsd_limit_m`) and call
:func:`nbvplan.runs.study.run_study_folder`; every option that sets a field of it takes its
default from the tree and its help from :data:`nbvplan.cli.fields.FIELD_HELP`. ``forest`` and
``render`` are small enough to call the simulator and the file writers themselves.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import sys
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from nbvplan.checks import check_integer
from nbvplan.cli.app import app
from nbvplan.cli.common import (
    CameraModelOption,
    CamerasOption,
    LazyProgress,
    MeshArgument,
    OutFolderOption,
    PriorDiscountKind,
    ResumeOption,
    camera_source,
    console,
    gsd_limit_m,
    handles_input_errors,
    option_errors,
    out_console,
    parse_numbers,
    parse_origin,
    progress_bars,
    search_area_options,
    warnings_as_lines,
)
from nbvplan.cli.fields import (
    SIM_CAMERA_HELP,
    cm_of_m,
    list_text,
    numbers_text,
    tree_option,
)
from nbvplan.errors import InputError
from nbvplan.fitness import PriorDiscount
from nbvplan.optimize import EvolutionConfig
from nbvplan.pose_box import PoseBoxOptions
from nbvplan.sim.forest import DEFAULT_NADIR_ALTITUDE_M, ForestConfig
from nbvplan.sim.forest_config import (
    CROWN_BASE_KINDS,
    CROWN_KINDS,
    UNDERSTORY_KINDS,
    forest_kind,
    understory_kind,
)
from nbvplan.sim.study import ALL_METHODS, StudyConfig

SIMULATED_ORIGIN_TEXT = "47.37,8.54,410"
"""Where ``nbvplan forest`` puts a forest unless told (--origin): near Zurich, where the
examples of this project lie. A simulated forest needs some place on the Earth for its search
area's GeoJSON and for missions; any other serves as well."""

FOREST_DEFAULTS = ForestConfig()
STUDY_DEFAULTS = StudyConfig()
_study = functools.partial(tree_option, StudyConfig)
_forest = functools.partial(tree_option, ForestConfig)
FOREST_OPTION_NAMES = {"n_targets": "--targets", "terrain_relief_m": "--relief",
                       "trees_per_hectare": "--trees-per-ha", "altitude_m": "--altitude"}
STUDY_OPTION_NAMES = {"methods": "--fitness", "models": "--model",
                      "reconstruction_canopy": "--canopy", "detect_extent_px": "--detect-extent",
                      "pose_noise": "--pose-noise", "area_size_m": "--area-size",
                      "ceiling_poses": "--ceiling"}
DEMO_METHODS = ("visibility", "geometry", "ground-visibility", "random", "nadir",
                "oblique-grid", "perimeter-ring")
"""The demo's methods: both fitnesses, J_v on the ground, and the four baselines (the
perimeter ring, the strongest of them in the forest that goes on, included)."""
DEMO_MODELS = ("truth", "reconstruction")
"""The demo plans on both: the true forest and the reconstruction of its nadir photos."""

Crowns = StrEnum("Crowns", {kind: kind for kind in CROWN_KINDS})
CrownBase = StrEnum("CrownBase", {kind: kind for kind in CROWN_BASE_KINDS})
TreesOption = Annotated[float, _forest("trees_per_hectare", "--trees-per-ha")]
ReliefOption = Annotated[float, _forest("terrain_relief_m", "--relief")]
CrownsOption = Annotated[Crowns, typer.Option(
    "--crowns", help="mixed (the calibrated default), broadleaf (wide crowns of flat leaves) "
    "or conifer (narrow, tall, dense cones).")]
CameraOption = Annotated[str, typer.Option("--camera", help=SIM_CAMERA_HELP)]
"""The camera of ``forest``'s nadir grid: the study's camera (``simulate --camera``)."""
CrownBaseOption = Annotated[CrownBase, typer.Option(
    "--crown-base", help="Crown base heights: default (2.5-5 m), low (1.5-3 m: little open "
    "space under the crowns) or high (4-7 m).")]
SurroundOption = Annotated[float, _forest("surround_m", "--surround")]
UnderstoryOption = Annotated[str, typer.Option(
    "--understory", help="What lies under the crowns: none (the paper's clean trunk space), "
    "light, default (25 % of the ground under shrubs and regeneration 0.2-2 m tall, dead "
    "lower branches, 40 fallen logs per hectare, 0.1 m of ground roughness) or dense. "
    "--surround 0 --understory none is the paper's world.",
    metavar="|".join(UNDERSTORY_KINDS))]
UNDERSTORY_DEFAULT = "default"
"""The understory of ``forest``, ``simulate`` and ``demo`` when --understory is not given: the
library's default forest's (:class:`~nbvplan.sim.forest_config.ForestConfig`)."""


def _forest_config(targets: int, trees_per_ha: float, relief: float, crowns: Crowns,
                   crown_base: CrownBase, surround: float = FOREST_DEFAULTS.surround_m,
                   understory: str = UNDERSTORY_DEFAULT) -> ForestConfig:
    """The forest the options describe (errors name the options)."""
    with option_errors(FOREST_OPTION_NAMES):
        kind = forest_kind(FOREST_DEFAULTS, crowns.value, crown_base.value)
        return understory_kind(dataclasses.replace(
            kind, n_targets=targets, terrain_relief_m=relief, trees_per_hectare=trees_per_ha,
            surround_m=surround), understory)


@app.command()
@handles_input_errors
def forest(
    out: OutFolderOption,
    seed: Annotated[int, typer.Option("--seed", help="Forest seed; the same seed, the same "
                                                     "forest.")] = 0,
    targets: Annotated[int, typer.Option("--targets", help="Hidden people under the crowns.")
                       ] = FOREST_DEFAULTS.n_targets,
    trees_per_ha: TreesOption = FOREST_DEFAULTS.trees_per_hectare,
    relief: ReliefOption = FOREST_DEFAULTS.terrain_relief_m,
    crowns: CrownsOption = Crowns.mixed,
    crown_base: CrownBaseOption = CrownBase.default,
    surround: SurroundOption = FOREST_DEFAULTS.surround_m,
    understory: UnderstoryOption = UNDERSTORY_DEFAULT,
    altitude: Annotated[float, typer.Option("--altitude", help="Altitude of the 6 x 6 nadir "
                                            "grid above ground, metres.")
                        ] = DEFAULT_NADIR_ALTITUDE_M,
    camera: CameraOption = "default",
    origin: Annotated[str, typer.Option(
        "--origin", help="LAT,LON,ALT (degrees, degrees, metres): where the forest lies, its "
        "mesh frame local ENU about this point; cameras.json records it, so plans, exports "
        "and GIS layers of the forest need no --origin.")] = SIMULATED_ORIGIN_TEXT,
) -> None:
    """Generate a random forest with hidden targets and its 36 initial nadir cameras.

    Writes scene.ply (no targets; the forest reaches --surround beyond the search area),
    area.geojson (the search area, WGS84), targets.ply, targets.json, cameras.json (the nadir
    grid over the area), reconstruction.ply (what photogrammetry of the nadir photos
    recovers: a 2.5D surface, no labels), top.png and oblique.png. Example: nbvplan forest
    --seed 1 --out forest1/
    """
    from nbvplan.camera import Camera
    from nbvplan.camera_presets import camera_preset
    from nbvplan.io.atomic import ensure_writable_dir
    from nbvplan.io.cameras import CameraFile, CameraRecord, write_camera_file
    from nbvplan.io.forest_files import write_area_geojson, write_forest, write_png
    from nbvplan.io.frames import MeshFrame
    from nbvplan.io.mesh import write_ply
    from nbvplan.sim.forest import default_intrinsics, generate_forest, initial_nadir_cameras
    from nbvplan.sim.reconstruction import reconstruct
    from nbvplan.sim.render import render

    config = _forest_config(targets, trees_per_ha, relief, crowns, crown_base, surround,
                            understory)
    geo_origin = parse_origin(origin)
    with option_errors(FOREST_OPTION_NAMES):
        check_integer("seed", seed, 0)
        if camera != "default":
            camera_preset(camera)
        out_dir = ensure_writable_dir(out, "--out")
        generated = generate_forest(config, np.random.default_rng(seed))
        intrinsics = (default_intrinsics() if camera == "default"
                      else camera_preset(camera).intrinsics())
        initial = initial_nadir_cameras(generated, intrinsics, altitude)
    written = write_forest(out_dir, generated, seed)
    write_area_geojson(out_dir / "area.geojson", generated.area_m, MeshFrame.enu(geo_origin))
    write_camera_file(out_dir / "cameras.json", CameraFile(
        intrinsics=intrinsics, cameras=tuple(CameraRecord(c, "initial") for c in initial),
        origin=geo_origin))
    reconstruction = reconstruct(generated.scene, initial)
    write_ply(out_dir / "reconstruction.ply", reconstruction.vertices_m, reconstruction.faces)
    x0, y0, x1, y1 = generated.area_m
    centre = ((x0 + x1) / 2, (y0 + y1) / 2)
    picture = default_intrinsics().scaled(1.5)  # the overview pictures, whatever the camera
    top_height = float(generated.scene.bounds_m[1, 2])
    views = {"top.png": Camera((centre[0], centre[1], top_height + 1.2 * (x1 - x0)), -90, 0,
                               picture),
             "oblique.png": Camera((centre[0], y0 - 0.8 * (y1 - y0), top_height + 0.6 * (x1 - x0)),
                                   -35, 0, picture)}
    scene = generated.scene_with_targets()
    for name, camera in views.items():
        write_png(out_dir / name, render(scene, camera, generated.face_target_ids()).rgb)
    width, depth = config.area_size_m
    out_console.print(f"forest: {generated.scene.n_faces} faces, {len(generated.trees)} trees, "
                      f"{len(generated.targets)} targets in the {width:g} m x {depth:g} m area "
                      f"({config.surround_m:g} m of forest around it, understory {understory}); "
                      f"wrote {', '.join(p.name for p in written)}, area.geojson, cameras.json, "
                      f"reconstruction.ply ({len(reconstruction.faces)} faces), top.png, "
                      f"oblique.png in {out_dir}")


@app.command("render")
@handles_input_errors
def render_views(
    mesh: MeshArgument,
    cameras: CamerasOption,
    out: Annotated[Path, typer.Option("--out", help="Output folder for one PNG per camera.")],
    names: Annotated[str | None, typer.Option(
        "--names", help="Comma-separated camera names (default: the planned cameras, else "
        "all).")] = None,
    targets: Annotated[Path | None, typer.Option("--targets", help="Targets mesh "
                                                 "(targets.ply) to show.")] = None,
    scale: Annotated[float, typer.Option("--scale", help="Resolution relative to the "
                                                         "camera's.")] = 1.0,
    camera_model: CameraModelOption = None,
    seed: Annotated[int, typer.Option("--seed", help="Unused (rendering is "
                                                     "deterministic).")] = 0,
) -> None:
    """Render chosen cameras of a plan as shaded PNGs (ground brown, foliage green, targets red).

    Example: nbvplan render forest/scene.ply --cameras plan/plan.json --targets forest/targets.ply
    --out renders/
    """
    from nbvplan.camera import Camera
    from nbvplan.io.atomic import ensure_writable_dir
    from nbvplan.io.forest_files import load_scene_with_targets, write_png
    from nbvplan.runs.inputs import read_camera_source
    from nbvplan.sim.render import render

    with option_errors():
        check_integer("seed", seed, 0)
    if not (math.isfinite(scale) and 0 < scale <= 8):
        raise InputError("--scale", "", f"must be in (0, 8], got {scale}")
    with warnings_as_lines():
        camera_file = read_camera_source(camera_source(cameras, camera_model))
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
    out_dir = ensure_writable_dir(out, "--out")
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
    out: OutFolderOption,
    runs: Annotated[int, _study("runs", "--runs")] = STUDY_DEFAULTS.runs,
    views: Annotated[int, _study("views", "--views")] = STUDY_DEFAULTS.views,
    fitness: Annotated[str, _study("methods", "--fitness", to_option=list_text)
                       ] = list_text(STUDY_DEFAULTS.methods),
    model: Annotated[str, _study("models", "--model", to_option=list_text)
                     ] = list_text(STUDY_DEFAULTS.models),
    canopy: Annotated[str, _study("reconstruction_canopy", "--canopy")
                      ] = STUDY_DEFAULTS.reconstruction_canopy,
    detect_extent: Annotated[str, _study("detect_extent_px", "--detect-extent",
                                         to_option=list_text)
                             ] = list_text(STUDY_DEFAULTS.detect_extent_px),
    camera: Annotated[str, _study("camera", "--camera")] = STUDY_DEFAULTS.camera,
    max_gsd: Annotated[float | None, _study("planner.max_gsd_m", "--max-gsd", metavar="CM",
                                            to_option=cm_of_m)
                       ] = cm_of_m(STUDY_DEFAULTS.planner.max_gsd_m),
    column_clearance: Annotated[float | None, _study(
        "pose_box.column_clearance_m", "--column-clearance", metavar="M", show_default=False)
    ] = STUDY_DEFAULTS.pose_box.column_clearance_m,
    pose_noise: Annotated[str | None, _study("pose_noise", "--pose-noise",
                                             to_option=numbers_text)
                          ] = numbers_text(STUDY_DEFAULTS.pose_noise),
    prior_rings: Annotated[str | None, _study("prior_rings_m", "--prior-rings",
                                              to_option=numbers_text)
                           ] = numbers_text(STUDY_DEFAULTS.prior_rings_m),
    prior_discount: Annotated[PriorDiscountKind, _study("planner.prior_discount.kind",
                                                        "--prior-discount")
                              ] = PriorDiscountKind[STUDY_DEFAULTS.planner.prior_discount.kind],
    p_view: Annotated[float, _study("planner.prior_discount.p_view", "--p-view")
                      ] = STUDY_DEFAULTS.planner.prior_discount.p_view,
    area_size: Annotated[str, _study("forest.area_size_m", "--area-size",
                                     to_option=numbers_text)
                         ] = numbers_text(STUDY_DEFAULTS.forest.area_size_m),
    robust: Annotated[str | None, _study("robust", "--robust", to_option=numbers_text)
                      ] = numbers_text(STUDY_DEFAULTS.robust),
    robust_copies: Annotated[int, _study("planner.robust_copies", "--robust-copies")
                             ] = STUDY_DEFAULTS.planner.robust_copies,
    trees_per_ha: TreesOption = FOREST_DEFAULTS.trees_per_hectare,
    relief: ReliefOption = FOREST_DEFAULTS.terrain_relief_m,
    crowns: CrownsOption = Crowns.mixed,
    crown_base: CrownBaseOption = CrownBase.default,
    surround: SurroundOption = FOREST_DEFAULTS.surround_m,
    understory: UnderstoryOption = UNDERSTORY_DEFAULT,
    search_area: Annotated[str | None, typer.Option(
        "--search-area", metavar="none|X0,Y0,X1,Y1|AREA.geojson|AREA.kml", help="Where the "
        "planned methods search: they count only the vertices inside it, and the pose box is "
        "its bounding box grown by the margin. Default: each forest's own area (where its "
        "targets lie; area.geojson of nbvplan forest); a box in the forest's frame; a "
        "GeoJSON/KML file, placed as nbvplan forest places a forest by default; none: every "
        "vertex of the mesh counts (the pose box stays the area's).", show_default=False)
    ] = None,
    population: Annotated[int, _study("planner.evolution.population", "--population")
                          ] = STUDY_DEFAULTS.planner.evolution.population,
    generations: Annotated[int, _study("planner.evolution.generations", "--generations")
                           ] = STUDY_DEFAULTS.planner.evolution.generations,
    jobs: Annotated[int | None, typer.Option("--jobs", help="Parallel runs (default: all "
                                                            "cores).")] = None,
    scheduler: Annotated[str | None, typer.Option(
        "--scheduler", help="Dask scheduler address, e.g. tcp://host:8786 (needs "
        "nbvplan[cluster]).")] = None,
    exact: Annotated[bool, _study("planner.exact", "--exact")] = STUDY_DEFAULTS.planner.exact,
    ceiling: Annotated[int | None, _study("ceiling_poses", "--ceiling", metavar="N",
                                          show_default=False)
                       ] = STUDY_DEFAULTS.ceiling_poses,
    resume: ResumeOption = False,
    seed: Annotated[int, _study("seed", "--seed")] = STUDY_DEFAULTS.seed,
) -> None:
    """Run the paper's simulated study: planned views against baselines on random forests.

    Writes results.json, summary.md and the figures; results.json after every finished run,
    so --resume goes on with the runs not finished. Example:
    nbvplan simulate --runs 18 --views 20 --fitness visibility,geometry --out study/
    """
    forest_config = _forest_config(FOREST_DEFAULTS.n_targets, trees_per_ha, relief, crowns,
                                   crown_base, surround, understory)
    with option_errors(STUDY_OPTION_NAMES):
        forest_config = dataclasses.replace(
            forest_config, area_size_m=parse_numbers(area_size, 2, "--area-size"))
        planner = dataclasses.replace(
            _study_planner(population, generations, exact), robust_copies=robust_copies,
            prior_discount=PriorDiscount(prior_discount.value, p_view),
            max_gsd_m=gsd_limit_m(max_gsd))
        config = StudyConfig(
            runs=runs, views=views, methods=_parse_methods(fitness), models=_parse_list(model),
            reconstruction_canopy=canopy, forest=forest_config,
            detect_extent_px=_parse_extents(detect_extent), camera=camera,
            pose_noise=parse_numbers(pose_noise, 2, "--pose-noise"),
            prior_rings_m=parse_numbers(prior_rings, 4, "--prior-rings"),
            robust=parse_numbers(robust, 2, "--robust"), planner=planner,
            pose_box=PoseBoxOptions(column_clearance_m=column_clearance),
            ceiling_poses=ceiling, seed=seed, **_study_search_area(search_area))
        if jobs is not None:
            check_integer("jobs", jobs, 1)
    command = "nbvplan simulate " + " ".join(a for a in sys.argv[2:] if a != "--resume") \
        if len(sys.argv) > 2 else None
    _run_study(out, config, jobs, scheduler, command, resume)


@app.command()
@handles_input_errors
def demo(
    out: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path("demo-out"),
    views: Annotated[int, _study("views", "--views")] = STUDY_DEFAULTS.views,
    exact: Annotated[bool, _study("planner.exact", "--exact")] = STUDY_DEFAULTS.planner.exact,
    surround: SurroundOption = FOREST_DEFAULTS.surround_m,
    understory: UnderstoryOption = UNDERSTORY_DEFAULT,
    seed: Annotated[int, _study("seed", "--seed")] = STUDY_DEFAULTS.seed,
) -> None:
    """One simulated forest: both fitness functions and J_v on the ground, planned on the
    true forest and on the reconstruction of its nadir photos, and the baselines.

    Takes one to two minutes on 2 cores (about 70 s of CPU time, on the island as in the
    forest that goes on). Example: nbvplan demo --out demo-out/
    """
    forest_config = _forest_config(FOREST_DEFAULTS.n_targets, FOREST_DEFAULTS.trees_per_hectare,
                                   FOREST_DEFAULTS.terrain_relief_m, Crowns.mixed,
                                   CrownBase.default, surround, understory)
    with option_errors(STUDY_OPTION_NAMES):
        evolution = STUDY_DEFAULTS.planner.evolution
        config = StudyConfig(runs=1, views=views, methods=DEMO_METHODS, models=DEMO_MODELS,
                             forest=forest_config, seed=seed, planner=_study_planner(
                                 evolution.population, evolution.generations, exact))
    world = ("" if (surround, understory) == (FOREST_DEFAULTS.surround_m, UNDERSTORY_DEFAULT)
             else f" --surround {surround:g} --understory {understory}")
    _run_study(out, config, None, None, f"nbvplan demo --views {views} --seed {seed}"
               + world + (" --exact" if exact else ""))


def _study_search_area(text: str | None) -> dict:
    """The StudyConfig fields of simulate's --search-area (see its help)."""
    import shapely

    from nbvplan.io.frames import MeshFrame

    if text is None:
        return {}
    if text.strip().lower() == "none":
        return {"search_area_roi": False}
    area = search_area_options(text).geometry(MeshFrame.enu(parse_origin(SIMULATED_ORIGIN_TEXT)))
    return {"search_area": shapely.to_wkt(area, rounding_precision=6)}


def _parse_extents(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(item) for item in _parse_list(text))
    except ValueError:
        raise InputError("--detect-extent", "", f"expected whole pixel counts, got {text!r}"
                         ) from None


def _parse_list(text: str) -> tuple[str, ...]:
    return tuple(item.strip() for item in text.split(",") if item.strip())


def _parse_methods(text: str) -> tuple[str, ...]:
    methods = tuple(m.strip() for m in text.split(",") if m.strip())
    unknown = [m for m in methods if m not in ALL_METHODS]
    if not methods or unknown:
        raise InputError("--fitness", "", f"unknown method {', '.join(unknown) or '(none)'}; "
                         f"choose from {', '.join(ALL_METHODS)}")
    return methods


def _study_planner(population: int, generations: int, exact: bool):
    """The study's planner template with the search options of ``simulate`` and ``demo``."""
    return dataclasses.replace(
        STUDY_DEFAULTS.planner, exact=exact,
        evolution=EvolutionConfig(population=population, generations=generations))


def _run_study(out: Path, config: StudyConfig, jobs, scheduler, command,
               resume: bool = False) -> None:
    from nbvplan.runs.study import run_study_folder

    with LazyProgress() as progress:
        task = None

        def on_start(n_done: int) -> None:
            nonlocal task
            task = progress.add_task("runs", total=config.runs, completed=n_done)

        def on_run(result, n_finished: int) -> None:
            progress.update(task, advance=1, info=f"run {result.run}: {result.seconds:.0f} s")
            if not console.is_terminal:
                console.print(f"run {result.run} finished in {result.seconds:.0f} s "
                              f"({n_finished} of {config.runs})")

        with option_errors():
            run = run_study_folder(config, out, jobs, scheduler, command, resume, on_run,
                                   on_start)
    # Plain text: the summary's "[min, max]" is not rich markup.
    out_console.print(run.summary_md, markup=False, highlight=False)
    out_console.print(f"wrote results.json, summary.md and {len(run.written) - 2} figures in "
                      f"{run.out_dir}")
