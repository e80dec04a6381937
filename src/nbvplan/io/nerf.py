"""NeRF, instant-ngp and nerfstudio ``transforms.json`` -> our cameras.

Each frame has a ``file_path`` and a ``transform_matrix``: the 4x4 camera-to-world matrix in
OpenGL camera axes (x right, y up, z backward: the camera looks along its -z). Intrinsics come
from the frame, else from the top level (per-frame values override): ``fl_x``/``fl_y`` in pixels
or ``camera_angle_x``/``camera_angle_y`` (the full field of view in radians), ``cx``/``cy`` in
pixels (default: the image centre), ``w``/``h`` in pixels. Where the image size is not given it
is read from the image's header (``file_path`` relative to the JSON's folder; the original NeRF
scenes omit the ``.png``), else the caller's intrinsics are used, else the frame is left out.

Cameras are named by their image's file name. The file's world frame is taken as ours
(nerfstudio's ``applied_transform``, from the frame of the data it was made from, is not
undone); an ``origin`` given by the caller is recorded. A ``camera_model`` other than a pinhole
(``OPENCV_FISHEYE``, ``EQUIRECTANGULAR``) is refused; lens distortion (``k1``... ``p2``) is
ignored with one warning. A frame whose matrix is scaled or mirrored (not a rotation) is left
out.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from nbvplan.camera import Intrinsics
from nbvplan.errors import InputError
from nbvplan.io.camera_conversion import (
    DISTORTION_IGNORED,
    ConversionNotes,
    camera_file_from,
    finite_number,
    located,
    nearest_rotation,
    pinhole_focal_px,
    positive_integer,
    read_json_document,
    roll_free_camera,
    warn_skipped,
)
from nbvplan.io.cameras import CameraFile
from nbvplan.io.frames import GeoOrigin, MeshFrame, as_frame

TRANSFORMS_NAME = "transforms.json"
"""The file looked for in a folder."""

PINHOLE_CAMERA_MODELS = ("OPENCV", "PINHOLE", "SIMPLE_PINHOLE")
"""``camera_model`` values read as a pinhole (OPENCV's distortion is ignored)."""

_DISTORTION_KEYS = ("k1", "k2", "k3", "k4", "p1", "p2")
_OPENCV_FROM_OPENGL_AXES = np.diag([1.0, -1.0, -1.0])


def find_transforms(path: str | os.PathLike) -> Path | None:
    """The transforms file: ``path`` itself, or ``transforms.json`` in the folder ``path``."""
    path = Path(path)
    if path.is_dir():
        path = path / TRANSFORMS_NAME
    return path if path.is_file() else None


def read_nerf(path: str | os.PathLike, *, intrinsics: Intrinsics | None = None,
              role: str = "initial", origin: GeoOrigin | None = None,
              frame: MeshFrame | None = None) -> CameraFile:
    """Read a ``transforms.json`` (or a folder holding one) into a camera file.

    Parameters
    ----------
    intrinsics : used for frames whose focal length or image size the file does not give
    role : ``initial`` or ``candidate``, for every camera
    origin : recorded as the file's origin (the file's frame is taken as ENU about it)
    frame : recorded as the file's mesh frame instead (the caller states the file is in it)

    Raises
    ------
    InputError
        Naming the file and the field: bad JSON or structure, a non-pinhole camera model, or no
        usable frame; single unusable frames are left out with a warning.
    """
    transforms = find_transforms(path)
    if transforms is None:
        raise InputError(str(path), "file", f"no {TRANSFORMS_NAME} found")
    source = str(transforms)
    mesh_frame = frame if frame is not None else as_frame(origin)
    document = _load(transforms)
    model = document.get("camera_model", "OPENCV")
    if model not in PINHOLE_CAMERA_MODELS:
        raise InputError(source, "camera_model", f"{str(model)[:30]!r} is not a pinhole camera")
    frames = document.get("frames")
    if not isinstance(frames, list) or not frames:
        raise InputError(source, "frames", "missing or empty")

    notes = ConversionNotes(source)
    cameras = []
    for index, frame in enumerate(frames):
        where = f"frames[{index}]"
        try:
            if not isinstance(frame, dict):
                raise InputError("", "", "must be an object")
            name = Path(str(frame.get("file_path") or f"frame_{index:04d}")).name
            k = _frame_intrinsics(frame, document, transforms.parent, intrinsics, notes)
            matrix = np.array(frame.get("transform_matrix"), dtype=np.float64)
            if matrix.shape not in ((4, 4), (3, 4)) or not np.isfinite(matrix).all():
                raise InputError("", "transform_matrix", "must be a finite 4x4 (or 3x4) matrix")
            rotation_world_from_gl = nearest_rotation(matrix[:3, :3])
        except (InputError, ValueError, TypeError) as error:
            if not isinstance(error, InputError):
                error = InputError("", "transform_matrix", "must be a matrix of numbers")
            warn_skipped(located(error, source, where))
            continue
        # The one axis change: OpenGL's camera (y up, z backward) -> OpenCV's (y down, z forward).
        rotation_world_from_cam = rotation_world_from_gl @ _OPENCV_FROM_OPENGL_AXES
        try:
            cameras.append(roll_free_camera(rotation_world_from_cam.T, matrix[:3, 3], k,
                                                name, source))
        except InputError as error:
            warn_skipped(error)
            continue
        if any(_level_value(frame, document, key) not in (None, 0, 0.0)
               for key in _DISTORTION_KEYS):
            notes.add(DISTORTION_IGNORED, "frame")
    notes.report()
    return camera_file_from(cameras, role, mesh_frame, source)


def _load(path: Path) -> dict:
    source = str(path)
    document = read_json_document(path)
    if not isinstance(document, dict):
        raise InputError(source, "top level", "must be an object with frames")
    return document


def _level_value(frame: dict, document: dict, key: str):
    """A frame's own value for ``key``, else the file's top-level one, else None."""
    return frame[key] if key in frame else document.get(key)


def _frame_intrinsics(frame: dict, document: dict, folder: Path,
                      fallback: Intrinsics | None, notes: ConversionNotes) -> Intrinsics:
    size = _image_size(frame, document, folder)
    focal = _focal_px(frame, document, size, notes) if size else None
    if size is None or focal is None:
        if fallback is None:
            raise InputError("", "intrinsics", "no image size or focal length (w, h, fl_x or "
                             "camera_angle_x; or give a camera model)")
        return fallback
    width, height = size
    cx = _level_value(frame, document, "cx")
    cy = _level_value(frame, document, "cy")
    return Intrinsics(width, height, focal,
                      width / 2.0 if cx is None else finite_number(cx, "cx"),
                      height / 2.0 if cy is None else finite_number(cy, "cy"))


def _image_size(frame: dict, document: dict, folder: Path) -> tuple[int, int] | None:
    width, height = _level_value(frame, document, "w"), _level_value(frame, document, "h")
    if width is not None and height is not None:
        return positive_integer(width, "w"), positive_integer(height, "h")
    file_path = frame.get("file_path")
    if not isinstance(file_path, str) or not file_path:
        return None
    image = folder / file_path
    for candidate in (image, image.with_name(image.name + ".png")):
        if candidate.is_file():
            try:
                with Image.open(candidate) as opened:  # reads the header only
                    return opened.size
            except (OSError, UnidentifiedImageError, ValueError):
                return None
    return None


def _focal_px(frame: dict, document: dict, size: tuple[int, int],
              notes: ConversionNotes) -> float | None:
    """fl_x/fl_y or the fields of view, the frame's before the file's; None when neither."""
    width, height = size
    fx = fy = None
    for level in (frame, document):
        if fx is None and "fl_x" in level:
            fx = finite_number(level["fl_x"], "fl_x")
        elif fx is None and "camera_angle_x" in level:
            fx = _focal_from_angle(level["camera_angle_x"], width, "camera_angle_x")
        if fy is None and "fl_y" in level:
            fy = finite_number(level["fl_y"], "fl_y")
        elif fy is None and "camera_angle_y" in level:
            fy = _focal_from_angle(level["camera_angle_y"], height, "camera_angle_y")
    if fx is None:
        return None
    return pinhole_focal_px(fx, fx if fy is None else fy, notes, "frame")


def _focal_from_angle(angle_rad: object, side_px: int, field: str) -> float:
    angle = finite_number(angle_rad, field)
    if not 0.0 < angle < math.pi:
        raise InputError("", field, f"must be in (0, pi) radians, got {angle!r}")
    return 0.5 * side_px / math.tan(0.5 * angle)
