"""OpenSfM and OpenDroneMap reconstructions (``reconstruction.json``) -> our cameras.

OpenSfM's file is a list of reconstructions, each with ``cameras`` (image size, focal length
and principal point normalised by ``max(width, height)``), ``shots`` (per image: the camera id,
an axis-angle ``rotation`` and a ``translation``, with ``x_cam = R x_world + t`` in OpenCV
camera axes) and, when the photos were geotagged, ``reference_lla``: the latitude, longitude
and altitude about which the world is local ENU (OpenSfM's "topocentric" frame).

Which frame the cameras are written in:

1. with ``reference_lla`` and a mesh frame given (an ``origin`` for local ENU, or a ``frame``,
   :class:`~nbvplan.io.frames.MeshFrame`): that frame (the topocentric cameras are carried
   over exactly, through ECEF).
2. else, with ``reference_lla`` inside an OpenDroneMap project (``<project>/opensfm/...``) with
   ``<project>/odm_georeferencing/coords.txt``: the frame of ODM's georeferenced meshes
   (``odm_texturing/odm_textured_model_geo.obj``, ``odm_meshing``), i.e. the CRS of coords.txt
   (a UTM zone) less its offset, so that mesh and cameras share one frame with no change to
   the mesh. Each camera is converted point by point through PROJ (position, and rotation
   turned by the meridian convergence at that point). The camera file records that frame (CRS
   and offset). Heights are the reference's heights, as in ODM's mesh.
3. else, with ``reference_lla``: ENU about it (the file's own frame), which is the origin.
4. without ``reference_lla`` (no geotags): the file's frame, taken as ours; a given frame is
   recorded as the camera file's.

ODM (2.x) moves OpenSfM's topocentric reconstruction to ``reconstruction.topocentric.json``
and writes in its place a ``reconstruction.json`` already in the grid frame, linearised about
the reference (about 1 m per km off at a zone's edge). This reader therefore reads the
topocentric file whenever it is there, also when ``reconstruction.json`` is named.

Only the first (largest) reconstruction is read; partial ones beside it have frames of their
own. Camera models: ``perspective``, ``brown``, ``radial`` and ``simple_radial`` become our
pinhole (lens distortion ignored); shots of fisheye or spherical cameras are left out.
"""

from __future__ import annotations

import json
import os
from collections import Counter
from pathlib import Path

import numpy as np

from nbvplan.camera import Intrinsics
from nbvplan.errors import InputError
from nbvplan.io.camera_conversion import (
    DISTORTION_IGNORED,
    ConversionNotes,
    camera_file_from,
    ecef_from_enu,
    finite_number,
    located,
    pinhole_focal_px,
    positive_integer,
    read_json_document,
    roll_free_cameras,
    rotation_from_axis_angle,
    short_repr,
    warn_skipped,
)
from nbvplan.io.cameras import CameraFile
from nbvplan.io.frames import GeoOrigin, MeshFrame, as_frame, read_odm_georeference

RECONSTRUCTION_NAMES = ("reconstruction.topocentric.json", "reconstruction.json")
"""File names looked for in an ``opensfm`` folder, in this order."""

PINHOLE_PROJECTIONS = ("perspective", "brown", "radial", "simple_radial")
"""OpenSfM camera models read as a pinhole (their distortion is ignored)."""

_DISTORTION_KEYS = ("k1", "k2", "k3", "p1", "p2")


def find_reconstruction(path: str | os.PathLike) -> Path | None:
    """The reconstruction file for a path: the file itself, or in a folder or its ``opensfm``.

    A named ``reconstruction.json`` with a ``reconstruction.topocentric.json`` beside it gives
    the latter (see the module docstring). None when there is none.
    """
    path = Path(path)
    if path.is_file():
        topocentric = path.with_name(RECONSTRUCTION_NAMES[0])
        if path.name == RECONSTRUCTION_NAMES[1] and topocentric.is_file():
            return topocentric
        return path
    for folder in (path / "opensfm", path):
        for name in RECONSTRUCTION_NAMES:
            if (folder / name).is_file():
                return folder / name
    return None


def odm_georeference_for(reconstruction: Path) -> Path | None:
    """``<project>/odm_georeferencing/coords.txt`` for ``<project>/opensfm/<file>``, if there."""
    if reconstruction.parent.name != "opensfm":
        return None
    coords = reconstruction.parent.parent / "odm_georeferencing" / "coords.txt"
    return coords if coords.is_file() else None


def read_opensfm(path: str | os.PathLike, *, role: str = "initial",
                 origin: GeoOrigin | None = None, frame: MeshFrame | None = None
                 ) -> CameraFile:
    """Read an OpenSfM/ODM reconstruction into a camera file (frames: module docstring).

    Parameters
    ----------
    path : a reconstruction JSON, an ``opensfm`` folder, or an ODM project folder
    role : ``initial`` or ``candidate``, for every camera
    origin : put the cameras in local ENU about this point
    frame : put the cameras in this mesh frame (instead of ``origin``)

    Raises
    ------
    InputError
        Naming the file and the field: no reconstruction, bad JSON or structure, or no usable
        shot. Single unusable shots are left out with a warning.
    """
    reconstruction_path = find_reconstruction(path)
    if reconstruction_path is None:
        raise InputError(str(path), "file", "no reconstruction.json (OpenSfM) found")
    source = str(reconstruction_path)
    reconstruction = _first_reconstruction(reconstruction_path)
    reference = _reference_lla(reconstruction, reconstruction_path)
    notes = ConversionNotes(source)
    models = _camera_models(reconstruction.get("cameras", {}), notes)
    shots = reconstruction.get("shots")
    if not isinstance(shots, dict) or not shots:
        raise InputError(source, "shots", "missing or empty: the reconstruction has no images")

    names, centers, rotations_world_from_cam, intrinsics = [], [], [], []
    unusable_model_shots: Counter[str] = Counter()
    for name, shot in shots.items():
        try:
            rotation_cam_from_world, center = _shot_pose(shot)
            camera_id = str(shot.get("camera"))
            if camera_id not in models:
                raise InputError("", "camera", f"unknown camera model {camera_id!r}")
        except InputError as error:
            warn_skipped(located(error, source, f"shots.{name}"))
            continue
        if isinstance(models[camera_id], InputError):
            unusable_model_shots[camera_id] += 1
            continue
        names.append(str(name))
        centers.append(center)
        rotations_world_from_cam.append(rotation_cam_from_world.T)
        intrinsics.append(models[camera_id])
    for camera_id, count in unusable_model_shots.items():
        warn_skipped(models[camera_id], count)
    if not names:
        raise InputError(source, "shots", "no usable shot (see the warnings)")

    centers_w = np.array(centers)
    rotations = np.array(rotations_world_from_cam)
    given = frame if frame is not None else as_frame(origin)
    target = _target_frame(reference, given, reconstruction_path)
    if target is not None:
        try:
            centers_w, rotations = target.local_from_ecef(
                *ecef_from_enu(centers_w, rotations, reference))
        except InputError as error:
            raise InputError(source, "shots", f"cannot put the cameras in "
                             f"{target.describe()}: {error.message}") from None
    cameras = roll_free_cameras(names, centers_w, rotations, intrinsics, source)
    notes.report()
    return camera_file_from(cameras, role, target or given, source)


def _target_frame(reference: GeoOrigin | None, given: MeshFrame | None,
                  reconstruction_path: Path) -> MeshFrame | None:
    """The frame to write in; None keeps the file's own frame unchanged."""
    if reference is None:
        return None
    if given is not None:
        return given
    coords = odm_georeference_for(reconstruction_path)
    if coords is not None:
        return read_odm_georeference(coords)
    return MeshFrame.enu(reference)


def _first_reconstruction(path: Path) -> dict:
    source = str(path)
    document = read_json_document(path)
    if isinstance(document, dict):
        document = [document]
    if not isinstance(document, list) or not document or not isinstance(document[0], dict):
        raise InputError(source, "top level", "expected a list of reconstructions")
    others = sum(len(r["shots"]) for r in document[1:]
                 if isinstance(r, dict) and isinstance(r.get("shots"), dict))
    if others:
        warn_skipped(InputError(source, "reconstructions", f"only the first of {len(document)} "
                                "is read (partial reconstructions have frames of their own)"),
                     others)
    return document[0]


def _reference_lla(reconstruction: dict, path: Path) -> GeoOrigin | None:
    """``reference_lla`` from the reconstruction, else from ``reference_lla.json`` beside it."""
    source = str(path)
    value = reconstruction.get("reference_lla")
    if value is None and (path.parent / "reference_lla.json").is_file():
        source = str(path.parent / "reference_lla.json")
        try:
            value = json.loads(Path(source).read_text(encoding="utf-8-sig"))
        except (OSError, ValueError, RecursionError) as exc:
            raise InputError(source, "file", f"cannot read as JSON ({str(exc)[:80]})") from None
    if value is None:
        return None
    if not isinstance(value, dict):
        raise InputError(source, "reference_lla", "must be an object")
    try:
        return GeoOrigin(*(finite_number(value.get(key), key)
                           for key in ("latitude", "longitude", "altitude")))
    except InputError as error:
        raise located(error, source, "reference_lla") from None


def _camera_models(cameras: object, notes: ConversionNotes
                   ) -> dict[str, Intrinsics | InputError]:
    """Camera id -> pinhole intrinsics in pixels, or why the model cannot be used."""
    if not isinstance(cameras, dict):
        raise InputError(notes.source, "cameras", "must be an object of camera models")
    models: dict[str, Intrinsics | InputError] = {}
    for camera_id, model in cameras.items():
        try:
            models[camera_id] = _pinhole(model, notes)
        except InputError as error:
            models[camera_id] = located(error, notes.source, f"cameras.{camera_id}")
            continue
        if any(model.get(key, 0.0) != 0.0 for key in _DISTORTION_KEYS):
            notes.add(DISTORTION_IGNORED, "camera model")
    return models


def _pinhole(model: object, notes: ConversionNotes) -> Intrinsics:
    """One OpenSfM camera model as our pinhole (pixels; OpenSfM normalises by the long side)."""
    if not isinstance(model, dict):
        raise InputError("", "", "must be an object")
    projection = model.get("projection_type", "perspective")
    if projection not in PINHOLE_PROJECTIONS:
        raise InputError("", "projection_type", f"{short_repr(projection)} is not a pinhole model")
    width = positive_integer(model.get("width"), "width")
    height = positive_integer(model.get("height"), "height")
    size = max(width, height)
    if projection == "perspective":
        fx = fy = finite_number(model.get("focal"), "focal") * size
        cx, cy = width / 2.0, height / 2.0
    else:
        fx = finite_number(model.get("focal_x"), "focal_x") * size
        fy = finite_number(model.get("focal_y", model.get("focal_x")), "focal_y") * size
        # OpenSfM's normalised image coordinates are 0 at the image centre.
        cx = width / 2.0 + finite_number(model.get("c_x", 0.0), "c_x") * size
        cy = height / 2.0 + finite_number(model.get("c_y", 0.0), "c_y") * size
    return Intrinsics(width, height, pinhole_focal_px(fx, fy, notes, "camera model"), cx, cy)


def _shot_pose(shot: object) -> tuple[np.ndarray, np.ndarray]:
    """A shot's (3, 3) camera-from-world rotation and (3,) centre in the reconstruction frame."""
    if not isinstance(shot, dict):
        raise InputError("", "", "must be an object")
    for key in ("rotation", "translation"):
        value = shot.get(key)
        if not (isinstance(value, list) and len(value) == 3):
            raise InputError("", key, "must be a list of 3 numbers")
        for v in value:
            finite_number(v, key)
    rotation = rotation_from_axis_angle(shot["rotation"])
    center = -rotation.T @ np.asarray(shot["translation"], dtype=np.float64)
    return rotation, center
