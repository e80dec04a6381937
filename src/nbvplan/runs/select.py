"""The ``select`` run: the best of a finite set of candidate cameras, greedily (brute force).

Writes ``plan.json`` and ``checkpoint.json`` after every pick, and at the end
``ranking.csv``, the coverage of the initial cameras and of initial + selected as coloured
PLYs (``coverage_initial.ply``, ``coverage_selected.ply``) and the two top-down pictures side
by side (``coverage.png``); with search segments, their table and map before and after the
selected photos (``segments.csv``, ``segments.json``, ``segments_map.png``). With a search area
the fitness, the shares and the segment table count only the vertices inside it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nbvplan.checks import check_choice, check_integer
from nbvplan.errors import InputError
from nbvplan.io.atomic import ensure_writable_dir
from nbvplan.io.checkpoint import UNUSED, input_fingerprint, options_record
from nbvplan.io.mesh import write_ply
from nbvplan.io.plan_file import write_ranking_csv
from nbvplan.planner import PlannerConfig, select_views
from nbvplan.planner_config import SEARCH_FIELDS, Plan, PlannedView
from nbvplan.roi import ROI_KINDS
from nbvplan.runs.coverage import (
    GroundOptions,
    area_colors,
    area_mask,
    camera_layers,
    check_segments_path,
    prepare_plan_segments,
    write_plan_segments,
)
from nbvplan.runs.inputs import (
    CameraSource,
    SceneModel,
    SearchAreaOptions,
    load_planning_inputs,
    read_camera_source,
)
from nbvplan.runs.plan import (
    NOT_IN_FINGERPRINT,
    PlanListener,
    check_derived_discount,
    input_files,
    planner_with_prior,
    prior_fingerprint_values,
    source_fingerprint_options,
    write_plan_outputs,
)
from nbvplan.runs.prior import PriorOptions
from nbvplan.runs.resume import PlanProgress, resume_views
from nbvplan.scene import Scene


@dataclass(frozen=True)
class SelectOptions:
    """What ``select`` picks and how; the defaults are the command line's. The pieces are
    ``plan``'s (:class:`~nbvplan.runs.plan.PlanOptions`), but the pose box: the candidates are
    where they are."""

    views: int = 20
    """How many candidates to pick (fewer when there are fewer)."""
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    """The fitness, its settings, the threads and the resolution rule (which the coverage
    files and the segment table count under too); brute force ignores the search's settings
    (:data:`~nbvplan.planner_config.SEARCH_FIELDS`), and the prior's discount is set as
    ``plan``'s (:meth:`planner_config`)."""
    roi: str = "all"
    """One of :data:`~nbvplan.roi.ROI_KINDS`."""
    model: SceneModel = field(default_factory=SceneModel)
    """What the planner makes of the mesh: the ground under it and its canopy."""
    segments: Path | None = None
    """Search segments (GeoJSON or KML polygons) to write the table for."""
    ground_cells: GroundOptions = field(default_factory=GroundOptions)
    """Cell size and POD model of the segment table."""
    prior: PriorOptions = field(default_factory=PriorOptions)
    """The lost-person prior that weights each vertex's fitness term (none by default)."""
    search_area: SearchAreaOptions = field(default_factory=SearchAreaOptions)
    """Where the person is searched for (as ``plan``'s): the fitness, the coverage files'
    shares and colours and the segment table count only there; none given: the whole mesh."""

    def __post_init__(self) -> None:
        check_integer("views", self.views, 1)
        check_segments_path(self.segments)
        check_choice("roi", self.roi, ROI_KINDS)
        check_derived_discount(self.planner)

    def planner_config(self) -> PlannerConfig:
        """``planner`` with the prior's discount, as ``plan``'s."""
        return planner_with_prior(self.planner, self.prior, self.ground_cells)

    def fingerprint_values(self) -> dict[str, object]:
        """For :func:`~nbvplan.io.checkpoint.options_record`: as ``plan``'s
        (:func:`~nbvplan.runs.plan.prior_fingerprint_values`), and the search's settings,
        which brute force never reads, left out."""
        return {**prior_fingerprint_values(self.prior),
                **{f"planner.{name}": UNUSED for name in SEARCH_FIELDS}}


@dataclass(frozen=True)
class SelectRun:
    """What a select run computed and wrote."""

    plan: Plan
    n_candidates: int
    """Candidates in the pool (those not already placed)."""
    n_left_out: int
    """Candidates left out because a placed camera has their name (the same photo)."""
    seen_share_initial: float
    """Share of mesh vertices (in the search area, with one) the initial cameras see."""
    seen_share_selected: float
    """... and with the selected photos."""
    out_dir: Path
    written: tuple[Path, ...]


def run_select(mesh: Path, cameras: CameraSource, candidates: CameraSource,
               options: SelectOptions, out: Path, resume: bool = False,
               listener: PlanListener | None = None) -> SelectRun:
    """Pick up to ``options.views`` of ``candidates`` after ``cameras``, into ``out``."""
    listener = listener or PlanListener()
    inputs = load_planning_inputs(mesh, cameras, options.model)
    camera_file = inputs.camera_file
    # Geotagged candidates go into the frame of the cameras already placed.
    candidate_file = read_camera_source(candidates, role="candidate",
                                        frame=candidates.frame or inputs.frame)
    area = options.search_area.polygon(inputs.scene, inputs.frame, options.roi)
    segments = prepare_plan_segments(options.segments, inputs.scene, inputs.frame, mesh,
                                     options.ground_cells, area)
    prior = options.prior.densities(inputs.scene, inputs.frame, options.roi)
    prior_record = options.prior.record(options.ground_cells.p_view)
    out_dir = ensure_writable_dir(out)
    placed = inputs.placed
    placed_names = {r.camera.name for r in placed}
    # A candidate named like a placed camera is that photo again: it is placed already.
    pool = [r.camera for r in candidate_file.cameras if r.camera.name not in placed_names]
    if not pool:
        raise InputError(str(candidates.path), "cameras", "every candidate is already placed")
    config = options.planner_config()
    fingerprint = input_fingerprint(
        "select", [*input_files(mesh, cameras, options.model, options.prior,
                               options.search_area), candidates.path], {
            "options": options_record(options, NOT_IN_FINGERPRINT),
            "source": source_fingerprint_options(cameras)})
    done: list[PlannedView] = []
    if resume:
        index_of = {camera.name: i for i, camera in enumerate(pool)}
        done = [dataclasses.replace(view, candidate_index=index_of.get(view.camera.name))
                for view in resume_views(out_dir, "select", fingerprint, None, [])]
    total = min(options.views, len(pool))
    progress = PlanProgress(out_dir, "select", fingerprint, camera_file, placed, done, total,
                            prior=prior_record)

    def on_view(view: PlannedView) -> None:
        progress.save(view)
        listener.view(view)

    listener.started(len(done), total)
    plan = select_views(inputs.scene, [r.camera for r in placed], pool, options.views, config,
                        roi=options.roi, on_view=on_view, done=done, prior=prior,
                        search_area=area)
    written = list(write_plan_outputs(out_dir, plan, camera_file, placed, prior_record))
    write_ranking_csv(out_dir / "ranking.csv", plan)
    written.append(out_dir / "ranking.csv")
    shares, coverage_files = write_selection_coverage(out_dir, inputs.scene, plan, config,
                                                      area_mask(inputs.scene, area))
    if segments is not None:
        coverage_files += write_plan_segments(
            out_dir, segments, inputs.scene, [r.camera for r in placed],
            [v.camera for v in plan.views], config,
            f"Ground coverage: before and after {len(plan.views)} selected photos")
    return SelectRun(plan, len(pool), len(candidate_file.cameras) - len(pool), *shares,
                     out_dir, (*written, *coverage_files))


def write_selection_coverage(out_dir: Path, scene: Scene, plan: Plan, config: PlannerConfig,
                             inside: np.ndarray | None = None
                             ) -> tuple[tuple[float, float], tuple[Path, ...]]:
    """Coverage of the initial cameras and of initial + selected (counted as
    :func:`~nbvplan.runs.coverage.camera_layers` counts under ``config``): a coloured PLY of
    each and the two top-down pictures side by side; returns the share of vertices each sees.
    ``inside``: (N,) bool, the vertices in the search area: the shares are theirs, and the
    PLYs grey the others."""
    from nbvplan.report.figures import coverage_figure

    layers, _ = camera_layers(scene, plan.initial, [v.camera for v in plan.views], config)
    before, after = layers["before"], layers["after"]
    scale = max(int(after.max()), 1)
    written = []
    for name, counts in (("coverage_initial.ply", before), ("coverage_selected.ply", after)):
        write_ply(out_dir / name, scene.vertices_m, scene.faces, face_labels=scene.face_labels,
                  vertex_colors=area_colors(counts, inside, scale),
                  vertex_scalars={"camera_count": counts.astype(np.float32)})
        written.append(out_dir / name)
    coverage_figure(scene.vertices_m, scene.faces,
                    {"initial": before, "initial + selected": after}, out_dir / "coverage.png")
    written.append(out_dir / "coverage.png")
    counted = slice(None) if inside is None else inside
    return (float(np.mean(before[counted] > 0)), float(np.mean(after[counted] > 0))), tuple(
        written)
