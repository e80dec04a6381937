"""The inputs every run that plans reads: a mesh, cameras from any camera source, and the
scene model made from the mesh (the ground under it and how to read its canopy)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from nbvplan.camera import Intrinsics
from nbvplan.checks import check_choice
from nbvplan.errors import InputError
from nbvplan.ground import GroundModel, estimate_ground, ground_from_mesh
from nbvplan.io.camera_conversion import UtmGridFrame
from nbvplan.io.camera_sources import mesh_georeference, read_cameras
from nbvplan.io.cameras import CameraFile, CameraRecord, GeoOrigin
from nbvplan.io.mesh import load_scene
from nbvplan.io.terrain import read_ground_raster
from nbvplan.planning_scene import CanopyModel, PlanningScene, planning_scene
from nbvplan.scene import Scene

CANOPY_KINDS = ("mesh", "slab")
"""How the planner reads the mesh's canopy: ``mesh`` as it is; ``slab`` as a 2.5D
photogrammetry canopy over open space (:class:`~nbvplan.planning_scene.CanopyModel`)."""
RASTER_SUFFIXES = (".tif", ".tiff")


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
            raise InputError("", "canopy", "slab needs a ground model: give --ground auto or "
                             "a ground file")

    @property
    def ground_file(self) -> Path | None:
        """The ground's file, when it is one."""
        return None if self.ground in ("none", "auto") else Path(self.ground)

    def fingerprint_options(self) -> dict:
        return {"ground": self.ground, "canopy": self.canopy}


def read_ground(model: SceneModel, scene: Scene, mesh_path: Path) -> GroundModel | None:
    """The ground model ``model`` asks for, in the mesh's frame.

    A GeoTIFF beside an OpenDroneMap mesh must be in the mesh's UTM zone (the mesh frame is
    the zone's grid shifted by ``coords.txt``); beside any other mesh it must be in the mesh's
    own frame (no CRS, or a local one). A ground mesh is rasterised, lowest surface per cell.
    """
    if model.ground == "none":
        return None
    if model.ground == "auto":
        return estimate_ground(scene.vertices_m, scene.faces)
    path = model.ground_file
    if not path.is_file():
        raise InputError(str(path), "--ground", "no such file (give none, auto, a DTM "
                         "GeoTIFF or a ground mesh)")
    if path.suffix.lower() in RASTER_SUFFIXES:
        frame = mesh_georeference(mesh_path)
        if frame is None:
            return read_ground_raster(path, crs=None)
        epsg = (32600 if frame.north else 32700) + frame.zone
        return read_ground_raster(path, crs=f"EPSG:{epsg}",
                                  offset_m=(frame.easting_offset_m, frame.northing_offset_m))
    ground_scene = load_scene(path)
    try:
        return ground_from_mesh(ground_scene.vertices_m, ground_scene.faces)
    except InputError as error:
        raise InputError(str(path), error.field, error.message) from None


@dataclass(frozen=True)
class CameraSource:
    """Where cameras come from and how to read them (see :func:`read_camera_source`)."""

    path: Path
    """Our camera file or pose CSV, a photo folder, COLMAP, OpenSfM/ODM, Metashape or NeRF."""
    camera_model: Intrinsics | None = None
    """Intrinsics for sources without any (pose CSVs, photos without a focal length)."""
    origin: GeoOrigin | None = None
    """ENU origin that geotagged photos are put about; None: the source's own or the mesh's."""


def read_camera_source(source: CameraSource, role: str = "initial",
                       origin: GeoOrigin | None = None,
                       photo_frame: UtmGridFrame | None = None) -> CameraFile:
    """The cameras of ``source`` (readers' warnings are Python warnings); ``origin`` overrides
    the source's, ``photo_frame`` is the mesh's geo-reference for geotagged photos."""
    return read_cameras(source.path, intrinsics=source.camera_model, role=role,
                        origin=origin or source.origin, photo_frame=photo_frame)


@dataclass(frozen=True, eq=False)
class PlanningInputs:
    """A validated mesh, the cameras beside it, and the frame geotagged photos went in."""

    scene: Scene
    """The scene to plan on: the mesh, or the planning scene made of it and its model."""
    camera_file: CameraFile
    photo_frame: UtmGridFrame | None
    """The mesh's OpenDroneMap grid frame, when the photos were put in it."""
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
    """Mesh and cameras, both validated (InputError naming the file), and the scene to plan
    on (``model``: the ground under the mesh and its canopy). Geotagged photos go in ENU about
    ``cameras.origin`` when given, else in the mesh's own geo-reference (an OpenDroneMap
    project's UTM grid), else about the first photo."""
    model = model or SceneModel()
    photo_frame = None if cameras.origin is not None else mesh_georeference(mesh)
    camera_file = read_camera_source(cameras, photo_frame=photo_frame)
    scene = load_scene(mesh)
    try:
        ground = read_ground(model, scene, mesh)
        if ground is None:
            return PlanningInputs(scene, camera_file, photo_frame)
        canopy = model.canopy_model if model.canopy == "slab" else None
        planning = planning_scene(scene, ground, canopy)
    except InputError as error:
        if error.source:
            raise
        # The ground model and the planning scene made with it come from --ground.
        source = str(model.ground_file) if model.ground_file else f"--ground {model.ground}"
        raise InputError(source, error.field, error.message) from None
    return PlanningInputs(planning.scene, camera_file, photo_frame, planning, ground)
