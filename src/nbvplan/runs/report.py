"""The ``report`` run: one self-contained HTML page for the output folder of a command.

Where the page's content comes from:

- ``plan`` and ``select`` folders (``plan.json``): the cameras and the planner's numbers
  (fitness, ``n_newly_seen``) from ``plan.json``; the mesh from ``--mesh``, which plan.json does
  not record; ``ranking.csv`` when ``select`` wrote one.
- ``simulate`` and ``demo`` folders (``results.json``): the study's configuration is rebuilt from
  results.json and the forest of its first finished run (run 0 of a complete study) regenerated
  with :func:`nbvplan.sim.study.make_forest`; the page shows that run's initial cameras and each
  method's views (one method at a time in the 3D view). ``--mesh`` replaces the regenerated
  forest. ``summary.md`` is shown as a table.
- Coverage: exact visibility of every mesh vertex from every camera (as ``nbvplan coverage``),
  under the resolution rule the views were planned with (``--max-gsd``, as plan.json or the
  study recorded it); views without the planner's ``n_newly_seen`` (study methods) get it
  counted the same way.
- Renders: meshes with face labels (the simulator's) get an image of every camera at
  :data:`RENDER_SCALE` of its size; a regenerated forest's images show its hidden targets.
- Route: :func:`nbvplan.flight.plan_route` orders each set's planned views from the take-off
  point (:func:`nbvplan.runs.export.takeoff_point`, as export finds it with ``--mesh``) with
  ``--seed``: the order ``nbvplan export`` flies with the same options, before the mesh checks
  that export runs with ``--mesh``.
- Search segments: ``segments.csv`` and its map ``segments_map.png``, when ``plan`` or
  ``select`` wrote them (``--segments``).
- Figures: every other PNG in the folder, embedded.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nbvplan.camera import Camera
from nbvplan.checks import check_integer, finite_array
from nbvplan.coverage import sequence_coverage
from nbvplan.errors import InputError
from nbvplan.flight import plan_route
from nbvplan.io.atomic import ensure_writable_dir, write_text_atomic
from nbvplan.io.cameras import CameraRecord, read_camera_file
from nbvplan.io.mesh import load_scene
from nbvplan.io.plan_file import recorded_max_gsd_m
from nbvplan.io.study_file import read_results_json, read_study_config
from nbvplan.report.html import DEFAULT_MAX_FACES, ReportCamera, ReportInputs, ViewSet, report_html
from nbvplan.roi import roi_vertex_ids
from nbvplan.runs.export import takeoff_point
from nbvplan.scene import Scene
from nbvplan.sim.render import render
from nbvplan.sim.study import make_forest
from nbvplan.visibility import VertexVisibility

RENDER_SCALE = 0.25
"""Renders in the page are this fraction of each camera's image size (160 x 120 for the
simulator's 640 x 480): about 13 kB of PNG each, enough to recognise what a view shows."""

SEGMENTS_MAP = "segments_map.png"
"""The segment map that ``plan``/``select`` write beside ``segments.csv``."""

TaskStarter = Callable[[str, int], Callable[[int], None]]
"""``on_task(name, total)`` announces a step of ``total`` items and returns ``advance(n)``."""


def _no_progress(name: str, total: int) -> Callable[[int], None]:
    return lambda n: None


@dataclass(frozen=True)
class ReportRun:
    """What a report run wrote."""

    out: Path
    size_bytes: int
    n_initial: int
    n_views: int
    n_faces: int


def run_report(folder: Path, out: Path, mesh: Path | None = None,
               max_faces: int = DEFAULT_MAX_FACES, home_m: tuple[float, ...] | None = None,
               seed: int = 0,
               on_task: TaskStarter = _no_progress) -> ReportRun:
    """Write the HTML page of ``folder`` (a plan, select, simulate or demo folder) to ``out``.

    ``home_m`` (x, y, z), or (x, y) on the mesh, and ``seed`` are the take-off point and the
    route search's seed, as ``nbvplan export`` takes them (None: the ground below the first
    initial camera, as export finds it with ``--mesh``).
    """
    check_integer("seed", seed, 0)
    check_integer("max_faces", max_faces, 1)
    if home_m is not None:
        finite_array("home_m", home_m, (len(home_m),))
    if out.is_dir():
        raise InputError(str(out), "out", "is a folder; give a file name")
    ensure_writable_dir(out.parent)
    if not folder.is_dir():
        raise InputError(str(folder), "", "is not a folder; give the output folder of plan, "
                         "select, simulate or demo")
    figures = tuple((path.name, _read_bytes(path)) for path in sorted(folder.glob("*.png"))
                    if path.name != SEGMENTS_MAP)
    ranking_csv, summary_md, segments_csv = (
        _read_text(folder / name) if (folder / name).is_file() else None
        for name in ("ranking.csv", "summary.md", "segments.csv"))
    segments_map = (_read_bytes(folder / SEGMENTS_MAP)
                    if segments_csv is not None and (folder / SEGMENTS_MAP).is_file() else None)
    if (folder / "plan.json").is_file():
        content = _plan_folder(folder, mesh)
    elif (folder / "results.json").is_file():
        content = _study_folder(folder, mesh)
    else:
        raise InputError(str(folder), "", "has neither plan.json (from plan or select) nor "
                         "results.json (from simulate or demo)")
    content = _with_coverage(content, on_task)
    if content.render_scene is not None:
        content = _with_renders(content, on_task)
    home_w, _ = takeoff_point(home_m, content.scene,
                              [CameraRecord(c.camera, "initial") for c in content.initial])
    view_sets = tuple(_with_route(view_set, home_w, seed) for view_set in content.view_sets)
    scene = content.scene
    inputs = ReportInputs(
        title=content.title, source=str(folder), vertices_m=scene.vertices_m,
        faces=scene.faces, initial=content.initial, initial_counts=content.initial_counts,
        view_sets=view_sets, ground_vertex_ids=_ground_vertex_ids(scene),
        figures=figures, ranking_csv=ranking_csv, summary_md=summary_md,
        segments_csv=segments_csv, segments_map_png=segments_map,
        mesh_source=content.mesh_source, max_faces=max_faces, max_gsd_m=content.max_gsd_m)
    page = report_html(inputs)
    write_text_atomic(out, page)
    return ReportRun(out, len(page.encode("utf-8")), len(content.initial),
                     sum(len(s.planned) for s in view_sets), scene.n_faces)


@dataclass(frozen=True, eq=False)
class _FolderContent:
    """What a folder gives the report, filled in step by step."""

    title: str
    scene: Scene
    """The mesh coverage is counted on (the planner's scene: no targets)."""
    initial: tuple[ReportCamera, ...]
    view_sets: tuple[ViewSet, ...]
    """One per plan or study method (their counts filled in by :func:`_with_coverage`)."""
    render_scene: Scene | None = None
    """The scene to render the cameras in, None for no renders."""
    face_target_ids: np.ndarray | None = None
    """(F,) int per face of ``render_scene`` its target id, -1 elsewhere; None without targets."""
    initial_counts: np.ndarray | None = None
    """(N,) int: per vertex, how many initial cameras see it (filled in by _with_coverage)."""
    mesh_source: str = ""
    max_gsd_m: float | None = None
    """The resolution rule the views were planned under (``--max-gsd``), which the coverage
    counts follow too; None: off."""


def _recorded_max_gsd_m(records) -> float | None:
    """The resolution rule a plan's planned views recorded, in metres; None
    where they recorded none, or different ones (plans of several runs on one another: then
    every pixel counts, as ``nbvplan coverage`` counts without ``--max-gsd``)."""
    limits = {recorded_max_gsd_m(r) for r in records}
    return limits.pop() if len(limits) == 1 else None


def _plan_folder(folder: Path, mesh: Path | None) -> _FolderContent:
    """Cameras of a ``plan``/``select`` folder (its plan.json), with the mesh from ``--mesh``."""

    if mesh is None:
        raise InputError(str(folder), "mesh", "a plan folder does not record its mesh; give "
                         "`mesh` with the mesh it was planned on")
    camera_file = read_camera_file(folder / "plan.json")
    scene = load_scene(mesh)
    initial = tuple(ReportCamera(r.camera, "initial") for r in camera_file.cameras
                    if r.role == "initial")
    planned = sorted((r for r in camera_file.cameras if r.role == "planned"),
                     key=lambda r: r.step)
    views = tuple(ReportCamera(r.camera, "planned", step=r.step, fitness=r.fitness,
                               n_newly_seen=_count_or_none(r.extra.get("n_newly_seen")))
                  for r in planned)
    command = "select" if (folder / "ranking.csv").is_file() else "plan"  # what wrote it
    no_counts = np.zeros(scene.n_vertices, dtype=np.int64)
    return _FolderContent(
        title=f"nbvplan {command}: {folder.resolve().name}", scene=scene, initial=initial,
        view_sets=(ViewSet("plan", views, no_counts),),
        render_scene=scene if scene.face_labels is not None else None, mesh_source=str(mesh),
        max_gsd_m=_recorded_max_gsd_m(planned))


def _study_folder(folder: Path, mesh: Path | None) -> _FolderContent:
    """Run 0 (the first finished run) of a ``simulate``/``demo`` folder, its forest regenerated
    from the study's configuration unless ``--mesh`` is given."""

    results_path = folder / "results.json"
    config = read_study_config(results_path)
    runs = read_results_json(results_path, config)
    if not runs:
        raise InputError(str(results_path), "runs", "no run has finished yet")
    run = runs[0]
    if mesh is None:
        forest = make_forest(config, run.run)
        if forest.scene.n_faces != run.n_faces:
            raise InputError(str(results_path), f"runs[{run.run}].n_faces",
                             f"the regenerated forest has {forest.scene.n_faces} faces, the "
                             f"study's had {run.n_faces} (another nbvplan version?); give "
                             "`mesh`")
        scene, render_scene = forest.scene, forest.scene_with_targets()
        face_target_ids = forest.face_target_ids()
        mesh_source = (f"(the forest of run {run.run}, regenerated from results.json; its "
                       "hidden targets appear in the renders)")
    else:
        scene = load_scene(mesh)
        render_scene = scene if scene.face_labels is not None else None
        face_target_ids, mesh_source = None, f"{mesh} (with the cameras of run {run.run})"

    def targets_in_view(pixels_per_target) -> int:
        return int(np.count_nonzero(np.asarray(pixels_per_target) > 0))

    initial = tuple(ReportCamera(c, "initial", targets_in_view=targets_in_view(pixels))
                    for c, pixels in zip(run.initial, run.initial_pixels, strict=True))
    no_counts = np.zeros(scene.n_vertices, dtype=np.int64)
    view_sets = []
    for name, method in run.methods.items():
        fitness = method.fitness or (None,) * len(method.cameras)  # baselines have none
        views = tuple(ReportCamera(camera, "planned", step=step, fitness=value,
                                   targets_in_view=targets_in_view(pixels))
                      for step, (camera, value, pixels) in enumerate(
                          zip(method.cameras, fitness, method.pixels_per_camera, strict=True),
                          start=1))
        view_sets.append(ViewSet(name, views, no_counts))
    return _FolderContent(
        title=f"nbvplan study: {folder.resolve().name}", scene=scene, initial=initial,
        view_sets=tuple(view_sets), render_scene=render_scene,
        face_target_ids=face_target_ids, mesh_source=mesh_source,
        max_gsd_m=config.planner.max_gsd_m)


def _with_coverage(content: _FolderContent, on_task: TaskStarter) -> _FolderContent:
    """Per vertex camera counts of the initial cameras and of each view set; each view's newly
    seen vertices where the folder did not have them (views counted in planned order)."""
    visibility = VertexVisibility(content.scene, max_gsd_m=content.max_gsd_m)
    n_cameras = len(content.initial) + sum(len(s.planned) for s in content.view_sets)
    advance = on_task("coverage", n_cameras)
    initial_counts = visibility.view_counts([c.camera for c in content.initial])
    advance(len(content.initial))
    view_sets = []
    for view_set in content.view_sets:
        added = sequence_coverage(visibility, initial_counts,
                                  [v.camera for v in view_set.planned], on_batch=advance)
        views = tuple(view if view.n_newly_seen is not None else
                      dataclasses.replace(view, n_newly_seen=newly_seen)
                      for view, newly_seen in zip(view_set.planned, added.newly_seen,
                                                  strict=True))
        view_sets.append(dataclasses.replace(view_set, planned=views,
                                             view_counts=added.counts))
    return dataclasses.replace(content, initial_counts=initial_counts,
                               view_sets=tuple(view_sets))


def _with_renders(content: _FolderContent, on_task: TaskStarter) -> _FolderContent:
    """Every camera with its image rendered at :data:`RENDER_SCALE`."""
    n_cameras = len(content.initial) + sum(len(s.planned) for s in content.view_sets)
    advance = on_task("renders", n_cameras)

    def rendered(view: ReportCamera) -> ReportCamera:
        camera = view.camera
        small = Camera(camera.position_m, camera.pitch_deg, camera.yaw_deg,
                       camera.intrinsics.scaled(RENDER_SCALE), camera.name)
        rgb = render(content.render_scene, small, content.face_target_ids).rgb
        advance(1)
        return dataclasses.replace(view, render_rgb=rgb)

    return dataclasses.replace(
        content, initial=tuple(rendered(c) for c in content.initial),
        view_sets=tuple(dataclasses.replace(s, planned=tuple(rendered(v) for v in s.planned))
                        for s in content.view_sets))


def _with_route(view_set: ViewSet, home_w: np.ndarray, seed: int) -> ViewSet:
    """The view set with its flight (see the module docstring); unchanged without views."""
    if not view_set.planned:
        return view_set
    # What each view is worth, as export weighs them: here it only orders drops (none happen
    # without a battery budget or the mesh checks), so the order is export's.
    values = np.array([v.n_newly_seen for v in view_set.planned], dtype=np.float64)
    route = plan_route([v.camera.name for v in view_set.planned],
                       np.array([v.camera.position_m for v in view_set.planned]), values,
                       np.random.default_rng(seed), home_w)
    note = (f"The order nbvplan export flies these views in with seed {seed}, from the "
            "take-off point and back; not checked against the mesh here (export with the "
            "mesh checks clearance and height, and may lift or drop views).")
    return dataclasses.replace(view_set, route=route, route_note=note)


def _ground_vertex_ids(scene: Scene) -> np.ndarray:
    return roi_vertex_ids(scene, "ground")


def _count_or_none(value) -> int | None:
    """A vertex count from a camera file's extra keys, or None where it is not one."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        return None
    return value


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as exc:
        raise InputError(str(path), "", f"cannot read ({exc.strerror or exc})") from None


def _read_text(path: Path) -> str:
    try:
        return _read_bytes(path).decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(str(path), "", "is not UTF-8 text") from None
