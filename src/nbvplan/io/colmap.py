"""COLMAP sparse models, text and binary -> our cameras.

A model folder holds ``cameras.txt``/``.bin`` (per camera id: model, image size, parameters) and
``images.txt``/``.bin`` (per image: quaternion ``qw qx qy qz`` and translation ``t`` with
``x_cam = R x_world + t`` in OpenCV camera axes, the camera id and the image name);
``points3D`` is not needed. When a folder has both forms, the binary one is read (what COLMAP
writes by default).

The model's world frame is taken as ours: COLMAP has no geo-reference (a model aligned to GPS
with ``model_aligner`` is in whatever frame it was aligned to). An ``origin`` given by the
caller is recorded as the camera file's origin, i.e. the caller states that the model's frame
is local ENU about that point.

Camera models ``SIMPLE_PINHOLE``, ``PINHOLE``, ``SIMPLE_RADIAL``, ``RADIAL``, ``OPENCV`` and
``FULL_OPENCV`` become our pinhole: the focal length is ``f`` or ``fx`` (the mean of ``fx`` and
``fy`` with a warning where they differ), the principal point is kept (COLMAP's pixel
coordinates, like ours, have the image centre at ``width / 2``), and lens distortion is ignored
(one warning per file). Images of fisheye and other models are left out with a warning.
"""

from __future__ import annotations

import math
import os
import struct
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nbvplan.camera import Intrinsics
from nbvplan.errors import InputError
from nbvplan.io.camera_conversion import (
    DISTORTION_IGNORED,
    ConversionNotes,
    camera_file_from,
    located,
    pinhole_focal_px,
    roll_free_camera,
    rotation_from_quaternion,
    warn_skipped,
)
from nbvplan.io.cameras import CameraFile
from nbvplan.io.frames import GeoOrigin, MeshFrame, as_frame

CAMERA_MODELS: dict[int, tuple[str, int]] = {
    0: ("SIMPLE_PINHOLE", 3), 1: ("PINHOLE", 4), 2: ("SIMPLE_RADIAL", 4), 3: ("RADIAL", 5),
    4: ("OPENCV", 8), 5: ("OPENCV_FISHEYE", 8), 6: ("FULL_OPENCV", 12), 7: ("FOV", 5),
    8: ("SIMPLE_RADIAL_FISHEYE", 4), 9: ("RADIAL_FISHEYE", 5), 10: ("THIN_PRISM_FISHEYE", 12),
    11: ("RAD_TAN_THIN_PRISM_FISHEYE", 16),
}
"""COLMAP's camera models: binary id -> (name, number of parameters)."""

PINHOLE_MODELS = {"SIMPLE_PINHOLE": 1, "SIMPLE_RADIAL": 1, "RADIAL": 1,
                  "PINHOLE": 2, "OPENCV": 2, "FULL_OPENCV": 2}
"""Models read as a pinhole -> how many focal lengths lead their parameters (f, or fx fy),
followed by cx, cy and then distortion."""

_PARAMETER_COUNTS = {name: count for name, count in CAMERA_MODELS.values()}
_MODEL_FOLDERS = (".", "sparse/0", "sparse")


@dataclass(frozen=True)
class _ColmapCamera:
    model: str
    width_px: int
    height_px: int
    params: tuple[float, ...]


@dataclass(frozen=True)
class _ColmapImage:
    quaternion_wxyz: tuple[float, float, float, float]
    translation: tuple[float, float, float]
    camera_id: int
    name: str


def find_colmap_model(path: str | os.PathLike) -> tuple[Path, str] | None:
    """(model folder, ``"bin"`` or ``"txt"``) for a model folder, a project folder with
    ``sparse/0`` or ``sparse``, or a ``cameras``/``images`` file; None when there is none."""
    path = Path(path)
    if path.is_file():
        path = path.parent
    for relative in _MODEL_FOLDERS:
        folder = path / relative
        for suffix in ("bin", "txt"):
            if all((folder / f"{part}.{suffix}").is_file() for part in ("cameras", "images")):
                return folder, suffix
    return None


def read_colmap(path: str | os.PathLike, *, role: str = "initial",
                origin: GeoOrigin | None = None, frame: MeshFrame | None = None
                ) -> CameraFile:
    """Read a COLMAP sparse model (text or binary) into a camera file.

    Parameters
    ----------
    path : a model folder, a folder with ``sparse/0`` or ``sparse``, or one of its files
    role : ``initial`` or ``candidate``, for every camera
    origin : recorded as the file's origin (the model's frame is taken as ENU about it)
    frame : recorded as the file's mesh frame instead (the caller states the model is in it)

    Raises
    ------
    InputError
        Naming the file and the field (``line N``, ``camera N``, ``image N``, ``bytes``...) for
        a malformed model, or when no image is usable; single unusable images are left out
        with a warning.
    """
    found = find_colmap_model(path)
    if found is None:
        raise InputError(str(path), "file", "no COLMAP model (cameras and images, .txt or .bin)")
    folder, suffix = found
    cameras_path, images_path = folder / f"cameras.{suffix}", folder / f"images.{suffix}"
    if suffix == "bin":
        colmap_cameras = _read_cameras_bin(cameras_path)
        images = _read_images_bin(images_path)
    else:
        colmap_cameras = _read_cameras_text(cameras_path)
        images = _read_images_text(images_path)
    notes = ConversionNotes(str(cameras_path))
    models = _pinhole_models(colmap_cameras, notes)

    source = str(images_path)
    cameras, unusable = [], Counter()
    for image_id, image in images.items():
        model = models.get(image.camera_id)
        if model is None:
            warn_skipped(InputError(source, f"image {image_id}",
                                    f"unknown camera id {image.camera_id}"))
            continue
        if isinstance(model, InputError):
            unusable[image.camera_id] += 1
            continue
        try:
            rotation = rotation_from_quaternion(image.quaternion_wxyz)
            center = -rotation.T @ np.asarray(image.translation)
            cameras.append(roll_free_camera(rotation, center, model, image.name, source))
        except InputError as error:
            warn_skipped(located(error, source, f"image {image_id}"))
    for camera_id, count in unusable.items():
        warn_skipped(models[camera_id], count)
    notes.report()
    return camera_file_from(cameras, role, frame if frame is not None else as_frame(origin),
                            source)


def _pinhole_models(cameras: dict[int, _ColmapCamera], notes: ConversionNotes
                    ) -> dict[int, Intrinsics | InputError]:
    """Camera id -> our pinhole, or why the model cannot be one."""
    source = notes.source
    models: dict[int, Intrinsics | InputError] = {}
    for camera_id, camera in cameras.items():
        where = f"camera {camera_id}"
        focal_count = PINHOLE_MODELS.get(camera.model)
        if focal_count is None:
            models[camera_id] = InputError(source, where,
                                           f"model {camera.model} is not a pinhole")
            continue
        fx = camera.params[0]
        fy = camera.params[focal_count - 1]
        cx, cy = camera.params[focal_count:focal_count + 2]
        try:
            focal = pinhole_focal_px(fx, fy, notes, "camera model")
            models[camera_id] = Intrinsics(camera.width_px, camera.height_px, focal, cx, cy)
        except InputError as error:
            models[camera_id] = located(error, source, where)
            continue
        if any(p != 0.0 for p in camera.params[focal_count + 2:]):
            notes.add(DISTORTION_IGNORED, "camera model")
    return models


# --- text ----------------------------------------------------------------------------------


def _text_lines(path: Path) -> list[str]:
    try:
        return path.read_bytes().decode("utf-8-sig").splitlines()
    except OSError as exc:
        raise InputError(str(path), "file", f"cannot read ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise InputError(str(path), "file", "not UTF-8 text") from None


def _read_cameras_text(path: Path) -> dict[int, _ColmapCamera]:
    """``CAMERA_ID MODEL WIDTH HEIGHT PARAMS...`` per line; ``#`` starts a comment line."""
    cameras: dict[int, _ColmapCamera] = {}
    for number, line in enumerate(_text_lines(path), start=1):
        fields = line.split()
        if not fields or fields[0].startswith("#"):
            continue
        where = f"line {number}"
        if len(fields) < 4:
            raise InputError(str(path), where, "expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS...")
        camera_id = _parse(int, fields[0], path, f"{where}.CAMERA_ID")
        model = fields[1]
        if model not in _PARAMETER_COUNTS:
            raise InputError(str(path), f"{where}.MODEL", f"unknown camera model {model[:30]!r}")
        params = tuple(_parse(float, f, path, f"{where}.PARAMS") for f in fields[4:])
        if len(params) != _PARAMETER_COUNTS[model]:
            raise InputError(str(path), f"{where}.PARAMS", f"{model} has "
                             f"{_PARAMETER_COUNTS[model]} parameters, got {len(params)}")
        cameras[camera_id] = _ColmapCamera(model, _parse(int, fields[2], path, f"{where}.WIDTH"),
                                           _parse(int, fields[3], path, f"{where}.HEIGHT"),
                                           params)
    return cameras


def _read_images_text(path: Path) -> dict[int, _ColmapImage]:
    """Two lines per image: ``IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME``, then its 2D
    points (possibly empty, never read). As in COLMAP, the line after an image line is always
    its points line."""
    images: dict[int, _ColmapImage] = {}
    lines = iter(enumerate(_text_lines(path), start=1))
    for number, line in lines:
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        where = f"line {number}"
        fields = line.split(maxsplit=9)
        if len(fields) < 10:
            raise InputError(str(path), where,
                             "expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME")
        image_id = _parse(int, fields[0], path, f"{where}.IMAGE_ID")
        numbers = [_parse(float, f, path, where) for f in fields[1:8]]
        images[image_id] = _ColmapImage(tuple(numbers[:4]), tuple(numbers[4:]),
                                        _parse(int, fields[8], path, f"{where}.CAMERA_ID"),
                                        fields[9].strip())
        next(lines, None)  # the image's 2D points
    return images


def _parse(kind: type, text: str, path: Path, where: str):
    try:
        value = kind(text)
    except ValueError:
        raise InputError(str(path), where, f"not a number: {text[:30]!r}") from None
    if kind is float and not math.isfinite(value):
        raise InputError(str(path), where, f"must be finite, got {text[:30]!r}")
    return value


# --- binary --------------------------------------------------------------------------------


class _Bytes:
    """Little-endian fields read from a byte string, with a clear error where it ends early."""

    def __init__(self, path: Path):
        self.source = str(path)
        try:
            self.data = path.read_bytes()
        except OSError as exc:
            raise InputError(self.source, "file", f"cannot read ({exc.strerror or exc})") from None
        self.offset = 0

    def read(self, fmt: str) -> tuple:
        size = struct.calcsize("<" + fmt)
        if self.offset + size > len(self.data):
            raise InputError(self.source, "bytes", f"file ends early at byte {len(self.data)}")
        values = struct.unpack_from("<" + fmt, self.data, self.offset)
        self.offset += size
        return values

    def skip(self, size: int) -> None:
        if self.offset + size > len(self.data):
            raise InputError(self.source, "bytes", f"file ends early at byte {len(self.data)}")
        self.offset += size

    def count(self, record_size: int, what: str) -> int:
        """A uint64 count of records of at least ``record_size`` bytes, checked to fit."""
        (count,) = self.read("Q")
        if count * record_size > len(self.data) - self.offset:
            raise InputError(self.source, "bytes", f"{count} {what} cannot fit in the file")
        return count

    def name(self) -> str:
        end = self.data.find(b"\x00", self.offset)
        if end < 0:
            raise InputError(self.source, "bytes", "image name without its terminating zero")
        raw, self.offset = self.data[self.offset:end], end + 1
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError:
            raise InputError(self.source, "bytes", "image name is not UTF-8") from None

    def finish(self) -> None:
        if self.offset != len(self.data):
            raise InputError(self.source, "bytes", f"{len(self.data) - self.offset} bytes "
                             "left over after the last record")


def _read_cameras_bin(path: Path) -> dict[int, _ColmapCamera]:
    """uint64 count; per camera int32 id, int32 model, uint64 width, uint64 height, doubles."""
    data = _Bytes(path)
    cameras: dict[int, _ColmapCamera] = {}
    for _ in range(data.count(24, "cameras")):
        camera_id, model_id, width, height = data.read("iiQQ")
        if model_id not in CAMERA_MODELS:
            raise InputError(str(path), f"camera {camera_id}", f"unknown model id {model_id}")
        model, n_params = CAMERA_MODELS[model_id]
        params = data.read(f"{n_params}d")
        if not all(math.isfinite(p) for p in params):
            raise InputError(str(path), f"camera {camera_id}", "parameters must be finite")
        cameras[camera_id] = _ColmapCamera(model, width, height, params)
    data.finish()
    return cameras


def _read_images_bin(path: Path) -> dict[int, _ColmapImage]:
    """uint64 count; per image int32 id, 4 doubles q, 3 doubles t, int32 camera id, the name
    ending in a zero byte, uint64 number of 2D points and 24 bytes per point (skipped)."""
    data = _Bytes(path)
    images: dict[int, _ColmapImage] = {}
    for _ in range(data.count(4 + 56 + 4 + 1 + 8, "images")):
        image_id, *pose, camera_id = data.read("i7di")
        name = data.name()
        data.skip(24 * data.count(24, "2D points"))
        if not all(math.isfinite(v) for v in pose):
            raise InputError(str(path), f"image {image_id}", "pose must be finite")
        images[image_id] = _ColmapImage(tuple(pose[:4]), tuple(pose[4:]), camera_id, name)
    data.finish()
    return images
