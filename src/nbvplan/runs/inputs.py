"""The inputs every run that plans reads: a mesh and cameras from any camera source."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from nbvplan.camera import Intrinsics
from nbvplan.io.camera_conversion import UtmGridFrame
from nbvplan.io.camera_sources import mesh_georeference, read_cameras
from nbvplan.io.cameras import CameraFile, CameraRecord, GeoOrigin
from nbvplan.io.mesh import load_scene
from nbvplan.scene import Scene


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
    camera_file: CameraFile
    photo_frame: UtmGridFrame | None
    """The mesh's OpenDroneMap grid frame, when the photos were put in it."""

    @property
    def placed(self) -> list[CameraRecord]:
        """The records of cameras already flown or planned (candidates are not placed)."""
        return [r for r in self.camera_file.cameras if r.role in ("initial", "planned")]


def load_planning_inputs(mesh: Path, cameras: CameraSource) -> PlanningInputs:
    """Mesh and cameras, both validated (InputError naming the file). Geotagged photos go in
    ENU about ``cameras.origin`` when given, else in the mesh's own geo-reference (an
    OpenDroneMap project's UTM grid), else about the first photo."""
    photo_frame = None if cameras.origin is not None else mesh_georeference(mesh)
    camera_file = read_camera_source(cameras, photo_frame=photo_frame)
    return PlanningInputs(load_scene(mesh), camera_file, photo_frame)
