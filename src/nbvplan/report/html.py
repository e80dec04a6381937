"""The report as one self-contained HTML page: a 3D view of the mesh and cameras, and the tables.

:func:`report_html` takes what the report shows — the mesh, each camera with its numbers, the
coverage counts, the routes, the figure files — and returns the page as text. It reads no
file and computes no visibility (:func:`nbvplan.runs.report.run_report` does both); it only encodes.

The page needs no network: the viewer (``viewer.js`` and ``viewer.css`` beside this module, a
small hand-written WebGL viewer) is inlined, and so is every byte of data: the mesh as base64 of
little-endian Float32 positions, Uint8 RGB colours and Uint32 triangle indices, the figures and
camera renders as base64 PNG.

Frames and units (docs/architecture.md): positions are metres in the mesh's frame, local ENU
(x east, y north, z up). The page stores them as float32 relative to the centre of the mesh's
bounding box (``centre_m`` in the data) so that UTM-sized coordinates keep millimetres; every
number a reader sees (tables, the info panel) is formatted here from the float64 input.

Large meshes are decimated for the browser by vertex clustering (:func:`decimate_for_browser`):
vertices are merged per cell of a uniform grid whose cell size is the smallest that brings the
triangle count to at most ``max_faces``. Unlike dropping faces, clustering leaves no holes in
the ground or crowns: the mesh keeps its look at a coarser resolution.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources

import numpy as np

from nbvplan.camera import Camera
from nbvplan.coverage import coverage_colors, coverage_shares
from nbvplan.errors import InputError
from nbvplan.flight import Route

DEFAULT_MAX_FACES = 150_000
"""Most triangles the browser gets by default: a 150k-face mesh (about 2 MB of data) opens in
well under a second on a laptop with integrated graphics."""

FRUSTUM_DEPTH_FRACTION = 0.1
"""A camera's frustum is drawn to this fraction of the mesh's larger horizontal side..."""
FRUSTUM_DEPTH_RANGE_M = (2.0, 30.0)
"""... clipped to this range in metres: a few metres on the paper's 30 m forest."""

_CLUSTER_SEARCH_STEPS = 40
"""Bisection steps over the log of the grid cell size (ample: each halves the bracket)."""
_GRID_LEVELS = 2**20
"""Finest grid of the cell-size search: the largest extent over this many cells. Three cell
indices of at most 2**20 pack into one int64 key."""


@dataclass(frozen=True)
class ReportCamera:
    """One camera as the report shows it."""

    camera: Camera
    """Pose (metres, world frame; degrees) and intrinsics; its name labels it everywhere."""
    role: str
    """``initial`` (flown before planning: drawn blue) or ``planned`` (drawn green)."""
    step: int | None = None
    """1-based order of a planned view."""
    fitness: float | None = None
    """The fitness the planner gave the view (J_v or J_d), where known."""
    n_newly_seen: int | None = None
    """Mesh vertices this view sees that no earlier camera (initial or planned) saw."""
    targets_in_view: int | None = None
    """Simulated targets (hidden people) with at least one pixel in this view's image."""
    render_rgb: np.ndarray | None = None
    """(H, W, 3) uint8: a rendered image of the view (simulator scenes), embedded as PNG."""

    def __post_init__(self) -> None:
        if self.role not in ("initial", "planned"):
            raise InputError("", "role", f"must be initial or planned, got {self.role!r}")
        if self.render_rgb is not None:
            rgb = np.asarray(self.render_rgb)
            if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
                raise InputError("", "render_rgb", f"expected (H, W, 3) uint8, got "
                                 f"{rgb.shape} {rgb.dtype}")


@dataclass(frozen=True, eq=False)
class ViewSet:
    """Planned views shown together: the views of one plan, or one method of a study."""

    name: str
    """``plan`` or the study method (``visibility``, ``random``...)."""
    planned: tuple[ReportCamera, ...]
    """The views, in planned order (each with role ``planned``)."""
    view_counts: np.ndarray
    """(N,) int: per mesh vertex, how many cameras see it: the initial ones and these."""
    route: Route | None = None
    """The flight through these views (:func:`nbvplan.flight.plan_route`), if one was made."""
    route_note: str = ""
    """How the route was made, shown under it (e.g. that it was not checked against the mesh)."""


@dataclass(frozen=True, eq=False)
class ReportInputs:
    """Everything one report shows."""

    title: str
    source: str
    """The output folder the report describes, as the user named it."""
    vertices_m: np.ndarray
    """(N, 3) float64, metres, world frame: the full mesh."""
    faces: np.ndarray
    """(F, 3) int indices into ``vertices_m``."""
    initial: tuple[ReportCamera, ...]
    initial_counts: np.ndarray
    """(N,) int: per vertex, how many initial cameras see it."""
    view_sets: tuple[ViewSet, ...]
    """At least one; the viewer shows one at a time (a study has one per method)."""
    ground_vertex_ids: np.ndarray | None = None
    """(G,) int: the ground vertices (the area people lie on), for the ground coverage column."""
    figures: tuple[tuple[str, bytes], ...] = ()
    """(file name, PNG bytes) of each figure, embedded as it is and captioned with its name."""
    ranking_csv: str | None = None
    """The text of ``ranking.csv`` from ``select``, shown as a table."""
    summary_md: str | None = None
    """The text of ``summary.md`` from ``simulate``/``demo``: headings, paragraphs, tables."""
    segments_csv: str | None = None
    """The text of ``segments.csv`` (the search-segment table of ``plan``/``select`` with
    ``--segments``), shown as a table with :attr:`segments_map_png`."""
    segments_map_png: bytes | None = None
    """The coverage map of the segments (``segments_map.png``)."""
    mesh_source: str = ""
    """Where the mesh came from (its file, or the regenerated forest), shown under the title."""
    notes: tuple[str, ...] = ()
    """Further lines shown under the title."""
    max_faces: int = DEFAULT_MAX_FACES
    """Most triangles sent to the browser (see :func:`decimate_for_browser`)."""
    max_gsd_m: float | None = None
    """The resolution rule the counts follow (``--max-gsd``), metres; None: any pixel counts."""

    def __post_init__(self) -> None:
        n_vertices = len(self.vertices_m)
        for name, counts in [("initial_counts", self.initial_counts),
                             *((f"view_sets[{s.name}].view_counts", s.view_counts)
                               for s in self.view_sets)]:
            if np.shape(counts) != (n_vertices,):
                raise InputError("", name, f"expected shape ({n_vertices},), got "
                                 f"{np.shape(counts)}")
        if not self.view_sets:
            raise InputError("", "view_sets", "needs at least one")
        if any(c.role != "initial" for c in self.initial):
            raise InputError("", "initial", "every camera must have role initial")
        if any(c.role != "planned" for s in self.view_sets for c in s.planned):
            raise InputError("", "view_sets", "every camera must have role planned")


@dataclass(frozen=True, eq=False)
class BrowserMesh:
    """The mesh as the browser gets it: the input, or its vertex clustering."""

    vertices_m: np.ndarray
    """(K, 3) float64, metres, world frame."""
    faces: np.ndarray
    """(G, 3) int64 indices into ``vertices_m``; G <= the requested maximum."""
    vertex_of_source: np.ndarray
    """(N,) int64: for each input vertex the browser vertex it became, -1 where it went with
    the faces that clustering collapsed."""
    cell_m: float | None = None
    """Side of the clustering grid's cells in metres; None when the mesh was kept as it is."""
    _sources_per_vertex: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        kept = self.vertex_of_source >= 0
        counts = np.bincount(self.vertex_of_source[kept], minlength=len(self.vertices_m))
        object.__setattr__(self, "_sources_per_vertex", counts)

    def vertex_means(self, values: np.ndarray) -> np.ndarray:
        """(K,) float64: per browser vertex, the mean of ``values`` ((N,) per input vertex)
        over the input vertices merged into it."""
        kept = self.vertex_of_source >= 0
        sums = np.bincount(self.vertex_of_source[kept], weights=np.asarray(values)[kept],
                           minlength=len(self.vertices_m))
        return sums / np.maximum(self._sources_per_vertex, 1)


def decimate_for_browser(vertices_m: np.ndarray, faces: np.ndarray,
                         max_faces: int = DEFAULT_MAX_FACES) -> BrowserMesh:
    """At most ``max_faces`` triangles that look like the mesh: vertex clustering on a grid.

    Meshes within the limit come back unchanged. Otherwise every vertex is moved into a cell of
    a uniform grid (cubes of side ``cell_m``) and each cell's vertices are merged into their
    mean; triangles with two corners in one cell vanish, and triangles that end up on the same
    three vertices are kept once. ``cell_m`` is the smallest (to within 0.1 %, by bisection over
    its logarithm) that brings the triangle count to ``max_faces`` or fewer. Deterministic.

    Parameters
    ----------
    vertices_m : (N, 3) float, metres, world frame
    faces : (F, 3) int indices into ``vertices_m``
    max_faces : >= 1

    Returns
    -------
    :class:`BrowserMesh` with at most ``max_faces`` faces.
    """
    vertices = np.asarray(vertices_m, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if isinstance(max_faces, bool) or not isinstance(max_faces, int | np.integer) \
            or max_faces < 1:
        raise InputError("", "max_faces", f"must be an integer >= 1, got {max_faces!r}")
    if len(faces) <= max_faces:
        return BrowserMesh(vertices, faces, np.arange(len(vertices)))
    lower = vertices.min(axis=0)
    extent = float((vertices.max(axis=0) - lower).max())
    if extent == 0.0:  # every vertex in one place: nothing to draw
        return BrowserMesh(vertices[:1], np.zeros((0, 3), np.int64),
                           np.zeros(len(vertices), np.int64), extent)
    # Bracket: at the finest cell size nothing merges (too many faces); at twice the extent
    # every vertex falls in one cell (no face left).
    low_log, high_log = math.log(extent / _GRID_LEVELS), math.log(2.0 * extent)
    for _ in range(_CLUSTER_SEARCH_STEPS):
        if high_log - low_log < 1e-3:
            break
        middle_log = 0.5 * (low_log + high_log)
        if len(_clustered_faces(vertices, faces, lower, math.exp(middle_log))[1]) <= max_faces:
            high_log = middle_log
        else:
            low_log = middle_log
    cell_m = math.exp(high_log)
    cluster, merged = _clustered_faces(vertices, faces, lower, cell_m)
    used, compact = np.unique(merged, return_inverse=True)
    vertex_of_cluster = np.full(cluster.max() + 1, -1, dtype=np.int64)
    vertex_of_cluster[used] = np.arange(len(used))
    vertex_of_source = vertex_of_cluster[cluster]
    kept = vertex_of_source >= 0
    members = np.bincount(vertex_of_source[kept], minlength=len(used))
    means = np.column_stack([np.bincount(vertex_of_source[kept], weights=vertices[kept, axis],
                                         minlength=len(used)) for axis in range(3)])
    return BrowserMesh(means / members[:, None], compact.reshape(-1, 3).astype(np.int64),
                       vertex_of_source, cell_m)


def _clustered_faces(vertices: np.ndarray, faces: np.ndarray, lower: np.ndarray,
                     cell_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering on a grid of cells of side ``cell_m`` (see
    :func:`decimate_for_browser`).

    Returns
    -------
    cluster : (N,) int64, per vertex its cell's index among the occupied cells
    merged : (G, 3) int64 the surviving triangles over cell indices, in input order
    """
    cells = np.minimum(np.floor((vertices - lower) / cell_m).astype(np.int64), _GRID_LEVELS - 1)
    keys = (cells[:, 0] * _GRID_LEVELS + cells[:, 1]) * _GRID_LEVELS + cells[:, 2]
    _, cluster = np.unique(keys, return_inverse=True)
    cluster = cluster.ravel()
    merged = cluster[faces]
    alive = ((merged[:, 0] != merged[:, 1]) & (merged[:, 1] != merged[:, 2])
             & (merged[:, 0] != merged[:, 2]))
    merged = merged[alive]
    # One triangle per vertex triple (either winding): keep the first, in input order.
    corners = np.sort(merged, axis=1)
    n_clusters = int(cluster.max()) + 1
    if n_clusters < 2**21:  # three indices pack into one int64 key: a fast 1-D unique
        triple = (corners[:, 0] * n_clusters + corners[:, 1]) * n_clusters + corners[:, 2]
        _, first = np.unique(triple, return_index=True)
    else:
        _, first = np.unique(corners, axis=0, return_index=True)
    return cluster, merged[np.sort(first)]


def frustum_points_w(camera: Camera, depth_m: float) -> np.ndarray:
    """(5, 3) float64, metres, world frame: the camera centre, then its image corners at
    ``depth_m`` along the viewing direction (top-left, top-right, bottom-right, bottom-left)."""
    k = camera.intrinsics
    corners_px = np.array([[0.0, 0.0], [k.width_px, 0.0], [k.width_px, k.height_px],
                           [0.0, k.height_px]])
    rays = camera.pixel_rays_w(corners_px)
    depths = rays @ camera.forward_w
    return np.vstack([camera.center_w, camera.center_w + rays * (depth_m / depths)[:, None]])


def report_html(inputs: ReportInputs) -> str:
    """The whole report page (UTF-8 text), ready to write to ``report.html``."""
    mesh = decimate_for_browser(inputs.vertices_m, inputs.faces, inputs.max_faces)
    lower, upper = inputs.vertices_m.min(axis=0), inputs.vertices_m.max(axis=0)
    centre = (lower + upper) / 2.0
    frustum_depth = float(np.clip(FRUSTUM_DEPTH_FRACTION * (upper - lower)[:2].max(),
                                  *FRUSTUM_DEPTH_RANGE_M))
    data = _viewer_data(inputs, mesh, centre, frustum_depth)
    sections = [
        _header(inputs, mesh),
        _viewer_section(inputs, data["colorScaleMax"]),
        _coverage_section(inputs),
        _cameras_section(inputs),
        _routes_section(inputs),
        _segments_section(inputs.segments_csv, inputs.segments_map_png),
        _ranking_section(inputs.ranking_csv),
        _summary_section(inputs.summary_md),
        _figures_section(inputs.figures),
    ]
    # "<" only occurs inside JSON strings, where \u003c means the same: no "</script>" ends early.
    data_json = json.dumps(data, separators=(",", ":")).replace("<", "\\u003c")
    return "\n".join([
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(inputs.title)}</title>",
        f"<style>\n{_asset('viewer.css')}</style>",
        "</head>",
        "<body>",
        *(s for s in sections if s),
        f'<script type="application/json" id="nbvplan-data">{data_json}</script>',
        f"<script>\n{_asset('viewer.js')}</script>",
        "</body>",
        "</html>",
        "",
    ])


# --- the viewer's data -------------------------------------------------------------------------


def _viewer_data(inputs: ReportInputs, mesh: BrowserMesh, centre: np.ndarray,
                 frustum_depth_m: float) -> dict:
    """The JSON the viewer reads: mesh buffers, one colouring per view set, the cameras."""
    color_max = max(1, int(max(np.max(s.view_counts, initial=0) for s in inputs.view_sets)))
    cameras = [_camera_data(c, -1, "initial", centre, frustum_depth_m) for c in inputs.initial]
    view_sets = []
    for index, view_set in enumerate(inputs.view_sets):
        cameras += [_camera_data(c, index, view_set.name, centre, frustum_depth_m)
                    for c in view_set.planned]
        colors = coverage_colors(mesh.vertex_means(view_set.view_counts), color_max)[:, :3]
        route = None
        if view_set.route is not None:
            route = _rounded(view_set.route.waypoints_w - centre)
        view_sets.append({"name": view_set.name, "colors": _base64(colors.astype(np.uint8)),
                          "route": route})
    positions = (mesh.vertices_m - centre).astype("<f4")
    return {
        "centreM": centre.tolist(),
        "mesh": {"vertexCount": len(mesh.vertices_m), "faceCount": len(mesh.faces),
                 "positions": _base64(positions), "indices": _base64(mesh.faces.astype("<u4"))},
        "colorScaleMax": color_max,
        "viewSets": view_sets,
        "cameras": cameras,
    }


def _camera_data(camera: ReportCamera, view_set: int, set_name: str, centre: np.ndarray,
                 frustum_depth_m: float) -> dict:
    return {
        "name": camera.camera.name,
        "role": camera.role,
        "viewSet": view_set,
        "setName": set_name,
        "fields": [[label, text] for label, text in camera_fields(camera)],
        "frustum": _rounded(frustum_points_w(camera.camera, frustum_depth_m) - centre),
        "render": None if camera.render_rgb is None else _base64_png(camera.render_rgb),
    }


def camera_fields(camera: ReportCamera) -> list[tuple[str, str]]:
    """What the info panel and the camera table say about a camera: (label, text) pairs."""
    x, y, z = camera.camera.position_m
    fields = [("x", f"{x:.2f} m"), ("y", f"{y:.2f} m"), ("z", f"{z:.2f} m"),
              ("pitch", f"{camera.camera.pitch_deg:.1f}°"),
              ("yaw", f"{camera.camera.yaw_deg:.1f}°")]
    if camera.step is not None:
        fields.append(("step", str(camera.step)))
    if camera.fitness is not None:
        fields.append(("fitness", f"{camera.fitness:.6g}"))
    if camera.n_newly_seen is not None:
        fields.append(("newly seen vertices", f"{camera.n_newly_seen:,}"))
    if camera.targets_in_view is not None:
        fields.append(("targets in view", str(camera.targets_in_view)))
    return fields


def _rounded(points: np.ndarray) -> list[list[float]]:
    # Millimetres are plenty for drawing, and keep the JSON short.
    return np.round(np.asarray(points, dtype=np.float64), 3).tolist()


def _base64(array: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(array).tobytes()).decode("ascii")


def _base64_png(rgb: np.ndarray) -> str:
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(np.asarray(rgb, dtype=np.uint8)).save(buffer, format="PNG", optimize=True)
    return base64.b64encode(buffer.getvalue()).decode("ascii")


def _asset(name: str) -> str:
    """A file of the viewer (``viewer.js``, ``viewer.css``), as text to inline."""
    return resources.files("nbvplan.report").joinpath(name).read_text(encoding="utf-8")


# --- the page's sections ---------------------------------------------------------------------


def _header(inputs: ReportInputs, mesh: BrowserMesh) -> str:
    n_faces = len(inputs.faces)
    if mesh.cell_m is None:
        shown = f"{n_faces:,} triangles, all shown"
    else:
        shown = (f"{n_faces:,} triangles; the 3D view shows {len(mesh.faces):,} (vertices "
                 f"merged on a {mesh.cell_m:.3g} m grid)")
    n_planned = sum(len(s.planned) for s in inputs.view_sets)
    lines = [f"Folder <code>{html.escape(inputs.source)}</code>",
             f"mesh{' ' if inputs.mesh_source else ''}{html.escape(inputs.mesh_source)}: "
             f"{len(inputs.vertices_m):,} vertices, {shown}",
             f"{len(inputs.initial)} initial cameras, {n_planned} planned views",
             *(html.escape(note) for note in inputs.notes)]
    items = "".join(f"<li>{line}</li>" for line in lines)
    return f"<header><h1>{html.escape(inputs.title)}</h1><ul class=\"facts\">{items}</ul></header>"


def _viewer_section(inputs: ReportInputs, color_max: int) -> str:
    names = [s.name for s in inputs.view_sets]
    picker = ""
    if len(names) > 1:
        options = "".join(f'<option value="{i}">{html.escape(n)}</option>'
                          for i, n in enumerate(names))
        picker = (f'<label>views <select id="nbvplan-view-set">{options}</select></label>')
    legend = _legend_gradient(color_max)
    return f"""<section id="viewer-section">
<h2>Scene</h2>
<div class="toolbar">{picker}
<label><input type="checkbox" id="nbvplan-show-initial" checked> initial cameras</label>
<label><input type="checkbox" id="nbvplan-show-route" checked> route</label>
<button type="button" id="nbvplan-reset">reset view</button>
<span class="hint">drag: turn · right-drag or shift-drag: move · wheel: zoom ·
click a camera dot</span></div>
<div class="viewer">
<canvas id="nbvplan-canvas" aria-label="3D view of the mesh and cameras"></canvas>
<aside id="nbvplan-info" aria-live="polite"><h3 id="nbvplan-info-title">Camera</h3>
<p id="nbvplan-info-hint">Click a camera dot (blue: initial, green: planned) to see its pose.</p>
<dl id="nbvplan-info-fields"></dl>
<img id="nbvplan-info-render" alt="render of the selected camera" hidden></aside>
</div>
<div class="legend"><span>coverage: cameras seeing each vertex</span>
<span class="swatch-row"><span>0</span><span class="gradient" style="background:{legend}">
</span><span>{color_max}</span></span>
<span><i class="key initial"></i> initial <i class="key planned"></i> planned
<i class="key route"></i> route</span></div>
<noscript><p>The 3D view needs JavaScript.</p></noscript>
</section>"""


def _legend_gradient(color_max: int) -> str:
    """A CSS linear-gradient with the mesh's own colour scale (:func:`coverage_colors`)."""
    stops = np.linspace(0.0, color_max, 9)
    colors = coverage_colors(stops, color_max)
    parts = [f"rgb({r},{g},{b}) {100 * i / (len(stops) - 1):.0f}%"
             for i, (r, g, b, _) in enumerate(colors.tolist())]
    return f"linear-gradient(to right, {', '.join(parts)})"


def _coverage_section(inputs: ReportInputs) -> str:
    head = ["cameras", "seen by 0", "by 1", "by 2", "by ≥ 3"]
    if inputs.ground_vertex_ids is not None:
        head.append("ground seen by ≥ 1")
    rows = [("initial only", inputs.initial_counts),
            *((f"initial + {s.name}", s.view_counts) for s in inputs.view_sets)]
    body = []
    for label, counts in rows:
        shares = coverage_shares(counts)
        cells = [label, *(f"{100 * shares[k]:.1f} %" for k in ("0", "1", "2", ">=3"))]
        if inputs.ground_vertex_ids is not None:
            ground = np.asarray(counts)[inputs.ground_vertex_ids]
            seen = float(np.mean(ground > 0)) if len(ground) else 0.0
            cells.append(f"{100 * seen:.1f} %")
        body.append(cells)
    rule = ("" if inputs.max_gsd_m is None else
            f", a camera counting only where one pixel covers at most "
            f"{100 * inputs.max_gsd_m:g} cm, as the views were planned (--max-gsd)")
    return ("<section><h2>Coverage</h2><p>Share of mesh vertices by how many cameras see them"
            f" (exact visibility on the full mesh{rule}).</p>" + _table(head, body)
            + "</section>")


def _cameras_section(inputs: ReportInputs) -> str:
    head = ["camera", "set", "x (m)", "y (m)", "z (m)", "pitch (°)", "yaw (°)", "step",
            "fitness", "newly seen", "targets in view"]
    rows = []
    index = 0
    for set_name, cameras in [("initial", inputs.initial),
                              *((s.name, s.planned) for s in inputs.view_sets)]:
        for camera in cameras:
            values = dict(camera_fields(camera))
            cells = [camera.camera.name, set_name,
                     *(values[k].removesuffix(" m").removesuffix("°")
                       for k in ("x", "y", "z", "pitch", "yaw")),
                     *(values.get(k, "") for k in ("step", "fitness", "newly seen vertices",
                                                   "targets in view"))]
            rows.append((index, cells))
            index += 1
    # Columns that no camera has (targets outside the simulator, fitness of initial cameras
    # only) are left out.
    shown = [c for c in range(len(head)) if any(cells[c] for _, cells in rows)]
    body = "".join(f'<tr data-camera="{i}">' + "".join(f"<td>{html.escape(cells[c])}</td>"
                                                        for c in shown) + "</tr>"
                   for i, cells in rows)
    header = "".join(f"<th>{html.escape(head[c])}</th>" for c in shown)
    return (f'<section><h2>Cameras</h2><p>Click a row to show the camera in the 3D view.</p>'
            f'<div class="scroll"><table id="nbvplan-cameras"><thead><tr>{header}</tr></thead>'
            f"<tbody>{body}</tbody></table></div></section>")


def _routes_section(inputs: ReportInputs) -> str:
    parts = []
    for view_set in inputs.view_sets:
        route = view_set.route
        if route is None:
            continue
        order = " → ".join(html.escape(route.names[i]) for i in route.order)
        dropped = "".join(f"<li>dropped {html.escape(d.name)}: {html.escape(d.reason)}</li>"
                          for d in route.dropped)
        parts.append(
            f"<h3>{html.escape(view_set.name)}</h3><p>{order}</p>"
            f"<p>{route.length_m:.0f} m from take-off at ({route.home_w[0]:.1f}, "
            f"{route.home_w[1]:.1f}, {route.home_w[2]:.1f}) and back (planned order "
            f"{route.planned_length_m:.0f} m); about {route.flight_time_s / 60:.1f} min "
            f"with the photos.</p>"
            + (f"<ul>{dropped}</ul>" if dropped else "")
            + (f'<p class="note">{html.escape(view_set.route_note)}</p>'
               if view_set.route_note else ""))
    if not parts:
        return ""
    return "<section><h2>Flight route</h2>" + "".join(parts) + "</section>"


def _ranking_section(text: str | None) -> str:
    if text is None:
        return ""
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        return ""
    return ("<section><h2>Ranked photos</h2><p>The candidates <code>select</code> picked, best"
            " first.</p>" + _table(rows[0], rows[1:]) + "</section>")


def _segments_section(text: str | None, map_png: bytes | None) -> str:
    if text is None:
        return ""
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        return ""
    head = [column.replace("_", " ").replace("ge1", "\u2265 1").replace("ge3", "\u2265 3")
            for column in rows[0]]
    picture = ""
    if map_png is not None:
        encoded = base64.b64encode(map_png).decode("ascii")
        picture = (f'<figure><img src="data:image/png;base64,{encoded}" alt="segments_map.png">'
                   "<figcaption>Ground coverage per cell before and after the planned views, "
                   "with the search segments</figcaption></figure>")
    return ('<section id="nbvplan-segments"><h2>Search segments</h2><p>Per segment: its '
            "ground area, the share of that ground seen by at least 1 and at least 3 cameras, "
            "and the probability of detection (POD: a cell seen by k cameras counts 1 - (1 - "
            "p_view)<sup>k</sup>, see segments.json), before and after the planned views.</p>"
            + _table(head, rows[1:]) + picture + "</section>")


def _summary_section(text: str | None) -> str:
    if text is None:
        return ""
    return ('<section class="summary"><h2>Study summary</h2>'
            + markdown_html(text) + "</section>")


def markdown_html(text: str) -> str:
    """The small Markdown subset our summaries use, as HTML: ``#`` headings, paragraphs, pipe
    tables and inline code. Everything else is shown as plain (escaped) text."""
    blocks: list[str] = []
    lines = text.splitlines()
    index = 0
    while index < len(lines):
        line = lines[index].strip()
        if not line:
            index += 1
        elif line.startswith("#"):
            level = min(len(line) - len(line.lstrip("#")) + 2, 6)
            blocks.append(f"<h{level}>{_inline(line.lstrip('#').strip())}</h{level}>")
            index += 1
        elif line.startswith("|"):
            rows = []
            while index < len(lines) and lines[index].strip().startswith("|"):
                cells = [c.strip() for c in lines[index].strip().strip("|").split("|")]
                if not all(set(c) <= set("-: ") for c in cells):  # the |---| rule row
                    rows.append(cells)
                index += 1
            blocks.append(_table(rows[0], rows[1:], _inline) if rows else "")
        else:
            paragraph = []
            while index < len(lines) and lines[index].strip() and \
                    not lines[index].strip().startswith(("#", "|")):
                paragraph.append(lines[index].strip())
                index += 1
            blocks.append(f"<p>{_inline(' '.join(paragraph))}</p>")
    return "\n".join(blocks)


def _inline(text: str) -> str:
    """Escaped text with `code` spans."""
    parts = text.split("`")
    if len(parts) % 2 == 0:  # an unmatched backtick: show the text as it is
        return html.escape(text)
    return "".join(f"<code>{html.escape(p)}</code>" if i % 2 else html.escape(p)
                   for i, p in enumerate(parts))


def _figures_section(figures: Sequence[tuple[str, bytes]]) -> str:
    if not figures:
        return ""
    items = []
    for file_name, png in figures:
        encoded = base64.b64encode(png).decode("ascii")
        name = html.escape(file_name)
        items.append(f'<figure><img src="data:image/png;base64,{encoded}" alt="{name}">'
                     f"<figcaption>{name}</figcaption></figure>")
    return '<section><h2>Figures</h2><div class="figures">' + "".join(items) + "</div></section>"


def _table(head: Sequence[str], rows: Sequence[Sequence[str]], cell=html.escape) -> str:
    header = "".join(f"<th>{cell(h)}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{cell(c)}</td>" for c in row) + "</tr>"
                   for row in rows)
    return f"<table><thead><tr>{header}</tr></thead><tbody>{body}</tbody></table>"
