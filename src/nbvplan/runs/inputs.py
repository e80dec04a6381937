"""The inputs every run that plans reads: a mesh, cameras from any camera source, the mesh
frame's geography, and the scene model made from the mesh (the ground under it and how to read
its canopy).

The mesh frame (:class:`~nbvplan.io.frames.MeshFrame`) is, in this order: the one the command
line gives (``--crs`` [``--offset``], or ``--origin`` for local ENU); the one the mesh's files
say (an OpenDroneMap project's ``coords.txt``, a ``.prj`` beside the mesh); the camera source's
own (a camera file's ``origin`` or ``frame``, OpenSfM's reference, the first DJI photo). Every
camera source is read into it, and the plan records it.

The search area (:class:`SearchAreaOptions`, ``--search-area``) is where the person is searched
for, apart from the mesh, which may reach beyond it: a box in the mesh frame, or the polygons
of a GeoJSON or KML file (CalTopo/SARTopo segments, a simulated forest's ``area.geojson``)
through the mesh frame, joined.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from nbvplan.camera import Intrinsics
from nbvplan.checks import check_choice, check_numbers
from nbvplan.errors import InputError
from nbvplan.ground import GroundModel, estimate_ground, ground_from_mesh
from nbvplan.io.camera_sources import read_cameras
from nbvplan.io.cameras import CameraFile, CameraRecord, GeoOrigin
from nbvplan.io.checkpoint import FILE, UNUSED
from nbvplan.io.frames import MeshFrame, as_frame, mesh_georeference
from nbvplan.io.gis import SEGMENT_SUFFIXES, local_geometry, read_segments
from nbvplan.io.mesh import load_scene
from nbvplan.io.terrain import read_ground_raster
from nbvplan.planning_scene import CanopyModel, PlanningScene, planning_scene
from nbvplan.roi import roi_vertex_ids
from nbvplan.scene import Scene

CANOPY_KINDS = ("mesh", "slab")
"""How the planner reads the mesh's canopy: ``mesh`` as it is; ``slab`` as a 2.5D
photogrammetry canopy over open space (:class:`~nbvplan.planning_scene.CanopyModel`)."""
RASTER_SUFFIXES = (".tif", ".tiff")
AREA_FILE_TOLERANCE_M = 0.001
"""A search area file's polygons are grown by this much: its WGS84 coordinates are rounded
(nbvplan writes 1e-8 degrees, about a millimetre), so that a vertex on an edge drawn along the
mesh's grid (the edge of a simulated forest's ``area.geojson``) stays inside, as it does in the
box of the same area."""
NO_FRAME = ("a GIS layer needs the mesh frame's geography: give `origin` LAT,LON,ALT (local "
            "ENU) or `crs` EPSG:XXXX [`offset_m` X,Y] (or a camera file that records its frame)")


@dataclass(frozen=True)
class SceneModel:
    """What the planner makes of the mesh: the ground under it and its canopy."""

    ground: str = "none"
    """``none`` (the mesh is all there is), ``auto`` (estimated from the mesh,
    :func:`~nbvplan.ground.estimate_ground`) or the path of a DTM GeoTIFF or a ground mesh."""
    canopy: str = "mesh"
    """One of :data:`CANOPY_KINDS`; ``slab`` needs a ground model."""
    canopy_model: CanopyModel = field(default_factory=CanopyModel)
    """The slab's settings, for ``canopy="slab"``."""

    def __post_init__(self) -> None:
        check_choice("canopy", self.canopy, CANOPY_KINDS)
        if not isinstance(self.ground, str) or not self.ground:
            raise InputError("", "ground", "must be none, auto or a file")
        if self.canopy == "slab" and self.ground == "none":
            raise InputError("", "canopy", "slab needs a ground model: give `ground` auto or "
                             "a ground file")

    @property
    def ground_file(self) -> Path | None:
        """The ground's file, when it is one."""
        return None if self.ground in ("none", "auto") else Path(self.ground)

    def fingerprint_values(self) -> dict[str, object]:
        """What the resume fingerprint holds instead (:func:`~nbvplan.io.checkpoint.
        options_record`): a ground file by its bytes (an input file), not its name; no slab
        settings for a canopy that is not the slab."""
        values: dict[str, object] = {} if self.ground_file is None else {"ground": FILE}
        if self.canopy != "slab":
            values["canopy_model"] = UNUSED
        return values


def read_ground(model: SceneModel, scene: Scene, mesh_path: Path,
                frame: MeshFrame | None = None) -> GroundModel | None:
    """The ground model ``model`` asks for, in the mesh's frame.

    A GeoTIFF must be in the mesh frame's CRS when that is a projected one (``frame``, else
    the mesh's georeference: an OpenDroneMap mesh's UTM zone, shifted by ``coords.txt``); for
    any other mesh it must be in the mesh's own frame (no CRS, or a local one). A ground mesh
    is rasterised, lowest surface per cell.
    """
    if model.ground == "none":
        return None
    if model.ground == "auto":
        return estimate_ground(scene.vertices_m, scene.faces)
    path = model.ground_file  # there: load_planning_inputs checked it
    if path.suffix.lower() in RASTER_SUFFIXES:
        frame = frame if frame is not None else mesh_georeference(mesh_path)
        if frame is None or frame.is_enu:
            return read_ground_raster(path, crs=None)
        ground = read_ground_raster(path, crs=frame.map_crs, offset_m=frame.offset_m[:2])
        if frame.offset_m[2] == 0.0:
            return ground
        return dataclasses.replace(ground, heights_m=ground.heights_m - frame.offset_m[2])
    ground_scene = load_scene(path)
    try:
        return ground_from_mesh(ground_scene.vertices_m, ground_scene.faces)
    except InputError as error:
        raise InputError(str(path), error.field, error.message) from None


@dataclass(frozen=True)
class FrameOptions:
    """Where the mesh frame lies, as the command line says: ``--crs`` and ``--offset``, or
    ``--origin`` (local ENU); nothing: the mesh's georeference or the cameras' own."""

    crs: str | None = None
    """A projected CRS in metres (``EPSG:32632``); checked with PROJ."""
    offset_m: tuple[float, ...] | None = None
    """(x, y) or (x, y, z) metres the mesh is shifted by from ``crs`` (mesh = CRS - offset)."""
    origin: GeoOrigin | None = None
    """The ENU frame's origin."""

    def __post_init__(self) -> None:
        if self.crs is not None and self.origin is not None:
            raise InputError("", "crs", "give `crs` (a projected mesh frame) or `origin` (local "
                             "ENU about a point), not both")
        if self.offset_m is not None:
            if self.crs is None:
                raise InputError("", "offset_m", "shifts a projected mesh frame: give `crs` too")
            if len(self.offset_m) not in (2, 3):
                raise InputError("", "offset_m", "needs 2 or 3 numbers (X,Y or X,Y,Z)")
            check_numbers("offset_m", self.offset_m, len(self.offset_m))
        self.frame()  # the CRS is checked with PROJ before anything is read

    def frame(self) -> MeshFrame | None:
        """The frame these options give, or None."""
        if self.crs is not None:
            return MeshFrame.projected(self.crs, self.offset_m or (0.0, 0.0, 0.0))
        return as_frame(self.origin)


@dataclass(frozen=True)
class CameraSource:
    """Where cameras come from and how to read them (see :func:`read_camera_source`)."""

    path: Path
    """Our camera file or pose CSV, a photo folder, COLMAP, OpenSfM/ODM, Metashape or NeRF."""
    camera_model: Intrinsics | None = None
    """Intrinsics for sources without any (pose CSVs, photos without a focal length)."""
    origin: GeoOrigin | None = None
    """Shorthand for ``frame``: local ENU about this point."""
    frame: MeshFrame | None = None
    """The mesh frame the command line gives, that geotagged sources are put in; None: the
    mesh's georeference or the source's own."""
    more_paths: tuple[Path, ...] = ()
    """Further sources of cameras already placed (e.g. the photos the planned flight took),
    read into the first source's frame and added to its cameras."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "more_paths", tuple(Path(p) for p in self.more_paths))
        frame = as_frame(self.origin, self.frame)
        object.__setattr__(self, "frame", frame)
        object.__setattr__(self, "origin", frame.origin if frame is not None else None)


def read_camera_source(source: CameraSource, role: str = "initial",
                       frame: MeshFrame | None = None) -> CameraFile:
    """The cameras of ``source`` (readers' warnings are Python warnings) in ``frame``, else
    in the source's own frame setting."""
    camera_file = read_cameras(source.path, intrinsics=source.camera_model, role=role,
                               frame=frame if frame is not None else source.frame)
    records = list(camera_file.cameras)
    names = {r.camera.name: str(source.path) for r in records}
    for path in source.more_paths:
        # Every source in the first one's frame: photos of the flight just flown land where
        # the plan put their views.
        more = read_cameras(path, intrinsics=source.camera_model, role=role,
                            frame=camera_file.frame or frame or source.frame)
        for index, record in enumerate(more.cameras):
            if record.camera.name in names:
                raise InputError(str(path), f"cameras[{index}].name",
                                 f"{record.camera.name!r} is a camera of "
                                 f"{names[record.camera.name]} already")
            names[record.camera.name] = str(path)
        records += more.cameras
    if not source.more_paths:
        return camera_file
    return dataclasses.replace(camera_file, cameras=tuple(records))


def mesh_frame(mesh: Path, cameras: CameraSource) -> MeshFrame | None:
    """The mesh frame before the cameras are read: the command line's, else the mesh's files'
    (see the module docstring); None leaves it to the camera source."""
    return cameras.frame if cameras.frame is not None else mesh_georeference(mesh)


@dataclass(frozen=True, eq=False)
class PlanningInputs:
    """A validated mesh, the cameras beside it, and the mesh frame they are in."""

    scene: Scene
    """The scene to plan on: the mesh, or the planning scene made of it and its model."""
    camera_file: CameraFile
    frame: MeshFrame | None
    """Where the mesh frame lies (the cameras' frame), None where nothing says."""
    planning: PlanningScene | None = None
    """How ``scene`` was made from the mesh, when a scene model asked for more than the mesh."""
    ground: GroundModel | None = None
    """The ground model under the mesh, when the scene model has one (``--ground``)."""

    @property
    def placed(self) -> list[CameraRecord]:
        """The records of cameras already flown or planned (candidates are not placed)."""
        return [r for r in self.camera_file.cameras if r.role in ("initial", "planned")]


def load_planning_inputs(mesh: Path, cameras: CameraSource,
                         model: SceneModel | None = None) -> PlanningInputs:
    """Mesh and cameras, both validated (InputError naming the file), the mesh frame (see the
    module docstring), and the scene to plan on (``model``: the ground under the mesh and its
    canopy)."""
    model = model or SceneModel()
    camera_file = read_camera_source(cameras, frame=mesh_frame(mesh, cameras))
    frame = camera_file.frame
    scene = load_scene(mesh)
    # A ground file that is not there is the ground field's error (not the file's): checked
    # before the try, which names the file for what reading it finds.
    if model.ground_file is not None and not model.ground_file.is_file():
        raise InputError("", "ground", f"{model.ground_file}: no such file (give none, auto, "
                         "a DTM GeoTIFF or a ground mesh)")
    try:
        ground = read_ground(model, scene, mesh, frame)
        if ground is None:
            return PlanningInputs(scene, camera_file, frame)
        canopy = model.canopy_model if model.canopy == "slab" else None
        planning = planning_scene(scene, ground, canopy)
    except InputError as error:
        if error.source:
            raise
        # The ground model and the planning scene made with it come from the ground field.
        if model.ground_file:
            raise InputError(str(model.ground_file), error.field, error.message) from None
        where = f"{error.field}: " if error.field else ""
        raise InputError("", "ground", f"({model.ground}) {where}{error.message}") from None
    return PlanningInputs(planning.scene, camera_file, frame, planning, ground)


@dataclass(frozen=True)
class SearchAreaOptions:
    """``--search-area``: where the person is searched for, apart from the mesh (see the module
    docstring). The fitness counts only the vertices inside it, the default pose box is its
    bounding box grown by the margin, and the coverage layers and tables count only there.
    Neither field: the whole mesh."""

    box_m: tuple[float, float, float, float] | None = None
    """(x0, y0, x1, y1): a box in the mesh frame, metres."""
    path: Path | None = None
    """GeoJSON or KML polygons (WGS84, as :func:`~nbvplan.io.gis.read_segments` reads
    ``--segments``), joined; they need the mesh frame's geography."""

    def __post_init__(self) -> None:
        if self.box_m is not None and self.path is not None:
            raise InputError("", "search_area", "give a box X0,Y0,X1,Y1 or a file, not both")
        if self.box_m is not None:
            x0, y0, x1, y1 = check_numbers("search_area", self.box_m, 4)
            if not (x1 > x0 and y1 > y0):
                raise InputError("", "search_area", f"X0,Y0,X1,Y1 needs X1 > X0 and Y1 > Y0, "
                                 f"got {x0:g},{y0:g},{x1:g},{y1:g}")
            object.__setattr__(self, "box_m", (x0, y0, x1, y1))
        if self.path is not None:
            object.__setattr__(self, "path", Path(self.path))
            if self.path.suffix.lower() not in SEGMENT_SUFFIXES:
                raise InputError(str(self.path), "search_area", "a search area is X0,Y0,X1,Y1 "
                                 "(metres, the mesh frame) or a .geojson or .kml file")

    @property
    def source(self) -> str:
        """What errors about the area name: the file, else nothing (the field names it)."""
        return str(self.path) if self.path is not None else ""

    def input_files(self) -> list[Path]:
        """The file the area is read from (its bytes go into the resume fingerprint)."""
        return [self.path] if self.path is not None else []

    def geometry(self, frame: MeshFrame | None):
        """The area as a shapely Polygon or MultiPolygon in the mesh frame's (x, y), metres
        (a file's grown by :data:`AREA_FILE_TOLERANCE_M`); None when not given. Raises
        InputError naming the file and the ``search_area`` field: no frame for a file, a file
        :func:`~nbvplan.io.gis.read_segments` refuses (unreadable, no polygon in it...)."""
        import shapely

        if self.box_m is not None:
            return shapely.box(*self.box_m)
        if self.path is None:
            return None
        if frame is None:
            raise InputError(self.source, "search_area", NO_FRAME.replace(
                "a GIS layer", "a search area file") + "; or give X0,Y0,X1,Y1")
        try:
            segments = read_segments(self.path, frame, role="the search area")
        except InputError as error:
            raise InputError(self.source, f"search_area {error.field}".strip(),
                             error.message) from None
        # Several polygons (segments of one search) are one area: their union.
        area = shapely.union_all([local_geometry(s.lonlat, frame) for s in segments])
        return area.buffer(AREA_FILE_TOLERANCE_M, join_style="mitre")

    def polygon(self, scene: Scene, frame: MeshFrame | None, roi: str = "all"):
        """:meth:`geometry`, checked to hold some vertex of ``scene``'s region ``roi``
        (InputError naming the file or the option otherwise)."""
        area = self.geometry(frame)
        if area is None:
            return None
        try:
            roi_vertex_ids(scene, roi, area)
        except InputError as error:
            where = "" if frame is None or self.path is None else (
                f" (the mesh frame is {frame.describe()}: is that right?)")
            raise InputError(self.source, "search_area",
                             error.message + where) from None
        return area
