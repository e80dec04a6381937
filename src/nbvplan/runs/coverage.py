"""The ``coverage`` run, and the ground coverage that ``plan`` and ``select`` write with segments.

``nbvplan coverage MESH --cameras CAMS --out FILE`` counts, per mesh vertex, the cameras that
see it (exact visibility, :func:`nbvplan.coverage.view_counts`) and writes, by the suffix of
``FILE``:

- ``.ply``: the mesh with the counts as a vertex scalar and as colours;
- ``.tif``: a Cloud Optimized GeoTIFF, per ground cell of ``cell_m`` how many cameras see the
  ground there (:mod:`nbvplan.segments`, :func:`nbvplan.io.gis.write_coverage_geotiff`);
- ``.geojson``, ``.kml``: the ground that no camera sees, as WGS84 polygons with their area.

With a resolution rule (``CoverageOptions.max_gsd_m``, the planner's) every count, layer and
table uses it: a camera counts for a vertex only where its ground sample distance there is at
most that.
With a search area (``--search-area``, :class:`~nbvplan.runs.inputs.SearchAreaOptions`) they
count only the vertices inside it: the shares over those, the ground cells whose vertex lies
inside (the layers cropped to them), the segment tables of ``coverage``, ``plan`` and
``select`` over those cells; the PLYs keep every vertex's count and grey those outside.

The ground (:func:`ground_faces`): the mesh's faces labelled ground (a simulated forest's, or
the ground model's with ``--ground``, which the planning scene labels so), else the faces
whose corners are all ground by the lowest-surface rule of ``--roi ground``
(:func:`nbvplan.roi.roi_vertex_ids`). Every GIS layer lies in the mesh frame's map CRS
(:attr:`MeshFrame.map_crs <nbvplan.io.frames.MeshFrame.map_crs>`), so it needs the frame: given
(``--crs``/``--origin``), the mesh's own (OpenDroneMap), or the camera file's.

With segments (``--segments``, GeoJSON or KML polygons), the table per segment
(:func:`nbvplan.segments.segment_coverage`) before and after the planned views, as CSV and JSON
beside ``FILE`` (``<stem>_segments.csv``, ``<stem>_segments.json``); ``plan`` and ``select``
write ``segments.csv``, ``segments.json`` and the map ``segments_map.png`` in their folder
(:func:`write_segment_outputs`). Everything is read and checked before anything is written.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nbvplan.camera import Camera
from nbvplan.checks import check_integer, check_number
from nbvplan.coverage import coverage_colors, coverage_shares, view_counts
from nbvplan.errors import InputError
from nbvplan.io.atomic import ensure_writable_dir
from nbvplan.io.frames import MeshFrame
from nbvplan.io.gis import (
    SEGMENT_SUFFIXES,
    Segment,
    read_segments,
    unseen_areas,
    write_coverage_geotiff,
    write_segment_table,
    write_unseen_layer,
)
from nbvplan.io.mesh import write_ply
from nbvplan.planner_config import PlannerConfig, check_max_gsd_m
from nbvplan.roi import roi_vertex_ids
from nbvplan.runs.inputs import (
    NO_FRAME,
    CameraSource,
    SceneModel,
    SearchAreaOptions,
    load_planning_inputs,
)
from nbvplan.scene import FaceLabel, Scene
from nbvplan.segments import (
    DEFAULT_P_VIEW,
    MAX_CELL_M,
    MIN_CELL_M,
    GroundGrid,
    SegmentCoverage,
    ground_grid,
    ground_shares,
    segment_coverage,
)

OUTPUT_KINDS = {".ply": "ply", ".tif": "tif", ".tiff": "tif", ".geojson": "geojson",
                ".kml": "kml"}
"""What ``coverage --out`` writes, by suffix."""

DEFAULT_CELL_M = 0.5
"""Default ground cell side of the GIS layers and the segment table, metres."""
OUTSIDE_GREY = (128, 128, 128, 255)
"""The colour of the vertices outside the search area in the coverage PLYs."""

@dataclass(frozen=True)
class GroundOptions:
    """How the ground is cut into cells and how the probability of detection counts."""

    cell_m: float = DEFAULT_CELL_M
    """Ground cell side, metres."""
    p_view: float = DEFAULT_P_VIEW
    """Probability that one camera seeing a cell finds a person there (the POD model of
    :mod:`nbvplan.segments`), in (0, 1]."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "cell_m", check_number("cell_m", self.cell_m, MIN_CELL_M,
                                                        MAX_CELL_M))
        object.__setattr__(self, "p_view", check_number("p_view", self.p_view, 0.0, 1.0,
                                                        low_open=True))


@dataclass(frozen=True)
class CoverageOptions:
    """What ``coverage`` counts and how; the defaults are the command line's."""

    model: SceneModel = field(default_factory=SceneModel)
    """The ground under the mesh and its canopy (as ``plan`` takes them)."""
    ground: GroundOptions = field(default_factory=GroundOptions)
    n_threads: int | None = None
    """Threads; None = every core. Never changes the counts."""
    max_gsd_m: float | None = None
    """The resolution rule a camera counts under, as the planner's
    (:attr:`~nbvplan.planner_config.PlannerConfig.max_gsd_m`); None = off."""
    search_area: SearchAreaOptions = field(default_factory=SearchAreaOptions)
    """Count only there: the shares, the GIS layers and the segment table (the PLY greys the
    vertices outside); none: the whole mesh."""

    def __post_init__(self) -> None:
        check_max_gsd_m(self.max_gsd_m)
        if self.n_threads is not None:
            check_integer("n_threads", self.n_threads, 1)


@dataclass(frozen=True, eq=False)
class GroundCoverage:
    """Per ground cell camera counts, per set of cameras, in the frame's map coordinates."""

    frame: MeshFrame
    grid: GroundGrid
    layers: Mapping[str, np.ndarray]
    """{label: (ny, nx) int64 cameras seeing the cell, -1 off the ground}, e.g. ``before``
    (the cameras placed before the plan) and ``after`` (with its views)."""
    descriptions: Mapping[str, str]
    """{label: which cameras, in words}."""

    def with_layers(self, vertex_layers: Mapping[str, np.ndarray],
                    descriptions: Mapping[str, str]) -> GroundCoverage:
        """The same ground with per-vertex count layers sampled on its cells."""
        return GroundCoverage(self.frame, self.grid, {
            label: self.grid.cell_values(counts) for label, counts in vertex_layers.items()},
            dict(descriptions))

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        ny, nx = self.grid.shape
        c = self.grid.cell_m
        return (self.grid.x0_m, self.grid.x0_m + nx * c, self.grid.y0_m, self.grid.y0_m + ny * c)


@dataclass(frozen=True, eq=False)
class CoverageRun:
    """What a coverage run computed and wrote."""

    out: Path
    written: tuple[Path, ...]
    n_vertices: int
    """Mesh vertices counted (those in the search area, with one)."""
    n_cameras: int
    vertex_shares: dict[str, float]
    """Share of those vertices seen by 0, 1, 2 and >= 3 cameras."""
    frame: MeshFrame | None
    ground: GroundCoverage | None = None
    """The ground cells, for the GIS layers and the table; None for a PLY alone."""
    unseen_area_m2: float | None = None
    """Ground no camera sees, m2 (the cells' area), for ``.geojson``/``.kml``."""
    segments: tuple[SegmentCoverage, ...] = ()
    in_search_area: bool = False
    """Whether everything was counted in a search area only."""


def ground_faces(scene: Scene) -> np.ndarray:
    """(F, 3) int64 faces of the ground (see the module docstring)."""
    labels = scene.face_labels
    if labels is not None and np.any(labels == FaceLabel.GROUND):
        return np.asarray(scene.faces[labels == FaceLabel.GROUND], dtype=np.int64)
    ground = np.zeros(scene.n_vertices, dtype=bool)
    ground[roi_vertex_ids(scene, "ground")] = True
    return np.asarray(scene.faces[ground[scene.faces].all(axis=1)], dtype=np.int64)


def ground_coverage(scene: Scene, frame: MeshFrame, cell_m: float, source: str = "",
                    inside: np.ndarray | None = None) -> GroundCoverage:
    """The scene's ground rasterised in ``frame``'s map CRS (no layers yet: see
    :meth:`GroundCoverage.with_layers`); with ``inside`` ((N,) bool per vertex: those in the
    search area), only the cells whose vertex is inside, the grid cropped to them
    (:meth:`GroundGrid.keeping`). Raises InputError naming ``source`` (the mesh) when the scene
    (or the search area) has no ground or the cells are too many (``--cell``)."""
    faces = ground_faces(scene)
    if inside is not None:
        # Only the triangles that reach into the area are rasterised: the mesh may go on far
        # beyond it.
        faces = faces[inside[faces].any(axis=1)]
    if len(faces) == 0:
        raise InputError(source, "ground", "the mesh has no ground faces to map" + (
            "" if inside is None else " in the search area"))
    used = np.unique(faces)
    xy = np.zeros((scene.n_vertices, 2))
    try:
        xy[used] = frame.map_from_local(scene.vertices_m[used])
        grid = ground_grid(xy, scene.vertices_m[:, 2], faces, cell_m)
    except InputError as error:
        raise InputError(source, error.field, error.message) from None
    if inside is not None:
        grid = grid.keeping(inside)
        if not grid.ground.any():
            raise InputError(source, "ground", f"no ground cell of {grid.cell_m:g} m takes a "
                             "vertex in the search area (a smaller `cell_m`?)")
    return GroundCoverage(frame, grid, {}, {})


def area_mask(scene: Scene, area) -> np.ndarray | None:
    """(N,) bool: the vertices in the search area ``area`` (mesh frame, see
    :func:`nbvplan.roi.roi_vertex_ids`); None without one."""
    if area is None:
        return None
    inside = np.zeros(scene.n_vertices, dtype=bool)
    inside[roi_vertex_ids(scene, "all", area)] = True
    return inside


def area_colors(counts: np.ndarray, inside: np.ndarray | None,
                max_count: int | None = None) -> np.ndarray:
    """(N, 4) uint8 coverage colours (:func:`nbvplan.coverage.coverage_colors`), grey outside
    the search area (``inside``; None: everywhere coloured), whose counts no table holds."""
    colors = coverage_colors(counts, max_count)
    if inside is not None:
        colors[~inside] = OUTSIDE_GREY
    return colors


def check_segments_path(path: Path | None) -> None:
    """A segment file has a suffix we read (checked before anything is loaded)."""
    if path is not None and path.suffix.lower() not in SEGMENT_SUFFIXES:
        raise InputError(str(path), "segments", "search segments are read from .geojson or "
                         ".kml")


def load_segments(path: Path, frame: MeshFrame | None, mesh: Path) -> tuple[Segment, ...]:
    """The segments of ``path`` in the frame's map coordinates; InputError without a frame."""
    if frame is None:
        raise InputError(str(mesh), "frame", NO_FRAME.replace("a GIS layer", "`segments`"))
    return read_segments(path, frame)


def segment_rows(coverage: GroundCoverage, segments: Sequence[Segment], p_view: float,
                 source: str) -> tuple[SegmentCoverage, ...]:
    """The table; InputError (``source``) when no segment holds any of the mesh's ground."""
    rows = segment_coverage(coverage.grid, [(s.name, s.polygon) for s in segments],
                            coverage.layers, p_view)
    if not any(row.ground_area_m2 > 0 for row in rows):
        raise InputError(source, "features", f"no segment overlaps the mesh's ground (the "
                         f"mesh frame is {coverage.frame.describe()}: is that right?)")
    return rows


def table_meta(coverage: GroundCoverage, p_view: float) -> dict:
    """What the JSON table says about itself."""
    return {"model": "per ground cell seen by k cameras, POD = 1 - (1 - p_view)^k; a "
                     "segment's POD and shares are over its ground cells (centres inside)",
            "p_view": p_view, "cell_m": coverage.grid.cell_m, "map_crs": coverage.frame.map_crs,
            "frame": coverage.frame.describe(),
            "ground_area_m2": round(float(coverage.grid.ground.sum())
                                    * coverage.grid.cell_area_m2, 3)}


def write_segment_outputs(out_dir: Path, coverage: GroundCoverage,
                          segments: Sequence[Segment], rows: Sequence[SegmentCoverage],
                          p_view: float, title: str = "") -> tuple[Path, ...]:
    """``segments.csv``, ``segments.json`` and ``segments_map.png`` in ``out_dir``."""
    from nbvplan.report.figures import ground_coverage_figure

    csv_path, json_path, png = (out_dir / name for name in (
        "segments.csv", "segments.json", "segments_map.png"))
    write_segment_table(csv_path, json_path, rows, coverage.descriptions,
                        table_meta(coverage, p_view))
    ground_coverage_figure(coverage.layers, coverage.extent_m, png,
                           [(s.name, s.polygon) for s in segments], coverage.frame.map_crs,
                           title=title or "Ground coverage by search segment")
    return csv_path, json_path, png


@dataclass(frozen=True, eq=False)
class PlanSegments:
    """The segments a ``plan`` or ``select`` run writes its table for, checked before it
    plans (:func:`prepare_plan_segments`)."""

    path: Path
    segments: tuple[Segment, ...]
    ground: GroundCoverage
    options: GroundOptions


def prepare_plan_segments(path: Path | None, scene: Scene, frame: MeshFrame | None,
                          mesh: Path, options: GroundOptions, search_area=None
                          ) -> PlanSegments | None:
    """Read ``path``'s segments and the ground they are counted on (with ``search_area``, a
    polygon in the mesh frame, only the ground in it), and check that they overlap it, before
    anything is planned or written; None without segments."""
    if path is None:
        return None
    segments = load_segments(path, frame, mesh)
    ground = ground_coverage(scene, frame, options.cell_m, str(mesh),
                             area_mask(scene, search_area))
    segment_rows(ground.with_layers({"ground": np.zeros(scene.n_vertices, np.int64)},
                                    {}), segments, options.p_view, str(path))
    return PlanSegments(path, segments, ground, options)


def write_plan_segments(out_dir: Path, prepared: PlanSegments, scene: Scene,
                        placed: Sequence[Camera], added: Sequence[Camera],
                        rule: PlannerConfig | CoverageOptions, title: str = ""
                        ) -> tuple[Path, ...]:
    """The table and map of a plan's views (``after``) against the cameras placed before
    them (``before``), into ``out_dir`` (:func:`write_segment_outputs`); counted as
    :func:`camera_layers` counts under ``rule``."""
    layers, descriptions = camera_layers(scene, placed, added, rule)
    coverage = prepared.ground.with_layers(layers, descriptions)
    rows = segment_rows(coverage, prepared.segments, prepared.options.p_view,
                        str(prepared.path))
    return write_segment_outputs(out_dir, coverage, prepared.segments, rows,
                                 prepared.options.p_view, title)


def camera_layers(scene: Scene, placed: Sequence[Camera], added: Sequence[Camera],
                  rule: PlannerConfig | CoverageOptions
                  ) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Per-vertex counts ``before`` (``placed``) and ``after`` (``placed`` + ``added``):
    (N,) int64 each, counted on ``rule.n_threads`` threads under its resolution rule (the
    plan's :class:`~nbvplan.planner_config.PlannerConfig`, or the coverage's options)."""
    def counts(cameras):
        return view_counts(scene, list(cameras), n_threads=rule.n_threads,
                           max_gsd_m=rule.max_gsd_m)

    before = counts(placed)
    after = before + (counts(added) if added else 0)
    return ({"before": before, "after": np.asarray(after, dtype=np.int64)},
            {"before": f"the {len(placed)} cameras placed before the planned views",
             "after": f"with the {len(added)} planned views ({len(placed) + len(added)} "
                      "cameras)"})


def run_coverage(mesh: Path, cameras: CameraSource, out: Path, options: CoverageOptions,
                 segments: Path | None = None) -> CoverageRun:
    """Count the cameras of ``cameras`` (all roles) on ``mesh`` and write ``out`` (its kind
    by suffix, see the module docstring) and, with ``segments``, the segment table."""
    kind = OUTPUT_KINDS.get(out.suffix.lower())
    if kind is None:
        raise InputError(str(out), "out", "coverage is written as .ply (mesh), .tif "
                         "(GeoTIFF of the ground) or .geojson/.kml (ground no camera sees)")
    if out.is_dir():
        raise InputError(str(out), "out", "is a folder; give a file name")
    check_segments_path(segments)
    inputs = load_planning_inputs(mesh, cameras, options.model)
    scene, camera_file, frame = inputs.scene, inputs.camera_file, inputs.frame
    if kind != "ply" and frame is None:
        raise InputError(str(mesh), "frame", NO_FRAME)
    found = load_segments(segments, frame, mesh) if segments is not None else ()
    inside = area_mask(scene, options.search_area.polygon(scene, frame))
    ground = None
    if kind != "ply" or found:
        # The ground is rasterised (and --cell checked) before the cameras are counted.
        ground = ground_coverage(scene, frame, options.ground.cell_m, str(mesh), inside)
    # Everything is read and checked: only now is the output's folder made.
    ensure_writable_dir(out.parent)
    planned = [r.camera for r in camera_file.cameras if r.role == "planned"]
    others = [r.camera for r in camera_file.cameras if r.role != "planned"]
    vertex_layers, descriptions = camera_layers(scene, others, planned, options)
    counts = vertex_layers["after"]
    rows: tuple[SegmentCoverage, ...] = ()
    if ground is not None:
        ground = ground.with_layers(vertex_layers, descriptions)
        if found:
            rows = segment_rows(ground, found, options.ground.p_view, str(segments))
    unseen = None
    if kind == "ply":
        write_ply(out, scene.vertices_m, scene.faces, face_labels=scene.face_labels,
                  vertex_colors=area_colors(counts, inside),
                  vertex_scalars={"camera_count": counts.astype(np.float32)})
    elif kind == "tif":
        write_coverage_geotiff(out, ground.grid, ground.layers["after"], frame,
                               f"{len(camera_file.cameras)} cameras of {cameras.path}")
    else:
        areas = unseen_areas(ground.grid, ground.layers["after"])
        unseen = sum(a.area_m2 for a in areas)
        write_unseen_layer(out, areas, frame, {"cell_m": ground.grid.cell_m,
                                               "cameras": len(camera_file.cameras)})
    written = [out]
    if rows:
        stem = out.with_suffix("")
        csv_path = stem.with_name(f"{stem.name}_segments.csv")
        json_path = stem.with_name(f"{stem.name}_segments.json")
        write_segment_table(csv_path, json_path, rows, ground.descriptions,
                            table_meta(ground, options.ground.p_view))
        written += [csv_path, json_path]
    counted = counts if inside is None else counts[inside]
    return CoverageRun(out, tuple(written), len(counted), len(camera_file.cameras),
                       coverage_shares(counted), frame, ground, unseen, rows,
                       inside is not None)


def ground_summary(coverage: GroundCoverage, p_view: float) -> dict[str, object]:
    """Whole-ground shares and POD per layer, for printing."""
    return {label: ground_shares(counts[counts >= 0], p_view)
            for label, counts in coverage.layers.items()}
