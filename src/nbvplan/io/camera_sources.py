"""Cameras from whatever the team has: the format told from the path, then the right reader.

=============  ===============================================================================
format         path
=============  ===============================================================================
``dji``        a folder of JPEGs, or one ``.jpg``/``.jpeg`` (:mod:`nbvplan.io.dji_photos`)
``colmap``     a COLMAP model folder (``cameras`` + ``images``, ``.txt`` or ``.bin``), a
               project folder with ``sparse/0`` or ``sparse``, or one of the model's files
               (:mod:`nbvplan.io.colmap`)
``opensfm``    ``reconstruction*.json``, a JSON list of reconstructions with ``shots``, an
               ``opensfm`` folder or an OpenDroneMap project folder (:mod:`nbvplan.io.opensfm`)
``nerf``       ``transforms*.json`` or a JSON object with ``frames``, or a folder holding
               ``transforms.json`` (:mod:`nbvplan.io.nerf`)
``metashape``  a ``.xml`` camera export (:mod:`nbvplan.io.metashape`)
``nbvplan``    our own camera file: any other ``.json`` with ``cameras``, or a pose ``.csv``
               (:mod:`nbvplan.io.cameras`)
=============  ===============================================================================

A folder is tried in the order COLMAP, NeRF, OpenSfM, photos, so that a project folder with an
``images`` subfolder beside its model is read as the model.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

from nbvplan.camera import Intrinsics
from nbvplan.errors import InputError
from nbvplan.io.cameras import CameraFile, GeoOrigin, read_camera_file
from nbvplan.io.colmap import find_colmap_model, read_colmap
from nbvplan.io.dji_photos import PHOTO_SUFFIXES, read_dji_photos
from nbvplan.io.frames import MeshFrame, as_frame, mesh_georeference  # noqa: F401 - re-export
from nbvplan.io.metashape import read_metashape
from nbvplan.io.nerf import TRANSFORMS_NAME, read_nerf
from nbvplan.io.opensfm import find_reconstruction, read_opensfm

CAMERA_FORMATS = ("dji", "colmap", "opensfm", "nerf", "metashape", "nbvplan")
"""What :func:`detect_camera_format` returns."""

_SNIFF_BYTES = 1 << 20
"""How much of a JSON file of unknown name is read to tell its format: enough for the first
keys of any of them."""


def detect_camera_format(path: str | os.PathLike) -> str:
    """The format of a camera source, one of :data:`CAMERA_FORMATS`, from its path (and, for
    a JSON file of another name, its first keys).

    Raises
    ------
    InputError
        Naming the path when it does not exist or is none of the formats.
    """
    path = Path(path)
    if path.is_dir():
        return _folder_format(path)
    if not path.is_file():
        raise InputError(str(path), "file", "does not exist")
    name, suffix = path.name.lower(), path.suffix.lower()
    if suffix in PHOTO_SUFFIXES:
        return "dji"
    if suffix == ".xml":
        return "metashape"
    if suffix == ".csv":
        return "nbvplan"
    if path.stem.lower() in ("cameras", "images", "points3d") and suffix in (".txt", ".bin"):
        if find_colmap_model(path) is not None:
            return "colmap"
    if suffix == ".json":
        if name.startswith("reconstruction"):
            return "opensfm"
        if name.startswith("transforms"):
            return "nerf"
        return _json_format(path)
    raise InputError(str(path), "format", "unknown camera source; expected a folder of photos, "
                     "a COLMAP model, reconstruction.json, transforms.json, a Metashape .xml, "
                     "or a camera file (.json, .csv)")


def read_cameras(path: str | os.PathLike, *, intrinsics: Intrinsics | None = None,
                 role: str = "initial", origin: GeoOrigin | None = None,
                 frame: MeshFrame | None = None) -> CameraFile:
    """Read cameras from any source :func:`detect_camera_format` knows, in our convention.

    Parameters
    ----------
    path : the source
    intrinsics : for sources that may lack them: photos without a focal length, NeRF frames
        without size or focal, and pose CSVs (which need them)
    role : ``initial`` or ``candidate``, for every camera read (our JSON files keep their own)
    origin : shorthand for ``frame``: local ENU about this point
    frame : the mesh frame (:class:`~nbvplan.io.frames.MeshFrame`); geotagged sources (photos,
        OpenSfM with a reference, georeferenced Metashape chunks) are put in it, for the others
        (COLMAP, NeRF, local Metashape chunks) it is recorded. Our JSON file gets it when it
        has none, and must be in it otherwise. None: each source's own (see its reader).

    Raises
    ------
    InputError
        Naming the path (or the file inside it) and the field for any problem.
    """
    try:
        frame = as_frame(origin, frame)
    except InputError as error:
        raise InputError(str(path), error.field, error.message) from None
    kind = detect_camera_format(path)
    if kind == "nbvplan":
        return _own_camera_file(path, intrinsics, role, frame)
    if kind == "dji":
        return read_dji_photos(path, intrinsics=intrinsics, role=role, frame=frame)
    if kind == "nerf":
        return read_nerf(path, intrinsics=intrinsics, role=role, frame=frame)
    reader = {"colmap": read_colmap, "opensfm": read_opensfm, "metashape": read_metashape}[kind]
    return reader(path, role=role, frame=frame)


def _own_camera_file(path: str | os.PathLike, intrinsics: Intrinsics | None, role: str,
                     frame: MeshFrame | None) -> CameraFile:
    camera_file = read_camera_file(path, intrinsics=intrinsics, role=role)
    if frame is None or camera_file.frame == frame:
        return camera_file
    if camera_file.frame is not None:
        raise InputError(str(path), "frame", f"the file's frame ({camera_file.frame.describe()}) "
                         f"differs from the mesh frame given ({frame.describe()}); its "
                         "positions are in its own")
    return dataclasses.replace(camera_file, origin=None, frame=frame)


def _folder_format(folder: Path) -> str:
    if find_colmap_model(folder) is not None:
        return "colmap"
    if (folder / TRANSFORMS_NAME).is_file():
        return "nerf"
    if find_reconstruction(folder) is not None:
        return "opensfm"
    try:
        has_photos = any(p.suffix.lower() in PHOTO_SUFFIXES for p in folder.iterdir())
    except OSError as exc:
        raise InputError(str(folder), "file", f"cannot list ({exc.strerror or exc})") from None
    if has_photos:
        return "dji"
    raise InputError(str(folder), "format", "no cameras found in the folder: expected JPEG "
                     "photos, a COLMAP model (cameras/images .txt or .bin, or sparse/0), "
                     "transforms.json or an OpenSfM/ODM reconstruction")


def _json_format(path: Path) -> str:
    """Tell a JSON file's format from its first keys (files of other names)."""
    try:
        with open(path, "rb") as handle:
            head = handle.read(_SNIFF_BYTES).decode("utf-8-sig", errors="replace")
    except OSError as exc:
        raise InputError(str(path), "file", f"cannot read ({exc.strerror or exc})") from None
    try:
        document = json.loads(head)
    except (ValueError, RecursionError):
        document = None  # longer than the sniffed part: judge by the text
    if isinstance(document, list) and document and isinstance(document[0], dict):
        if "shots" in document[0]:
            return "opensfm"
    if isinstance(document, dict):
        if "frames" in document:
            return "nerf"
        if "shots" in document:
            return "opensfm"
        return "nbvplan"
    text = head.lstrip()
    if text.startswith("[") and '"shots"' in text:
        return "opensfm"
    if text.startswith("{") and '"frames"' in text:
        return "nerf"
    return "nbvplan"
