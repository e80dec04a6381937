"""The camera file (JSON) and a plain CSV of poses: read, validate, write.

The JSON camera file holds default intrinsics, an optional geographic origin of the local frame
and a list of cameras, each with a role::

    {
      "intrinsics": {"width_px": 640, "height_px": 480, "hfov_deg": 70.0},
      "origin": {"lat_deg": 47.1, "lon_deg": 8.5, "alt_m": 410.0},
      "cameras": [
        {"name": "init_00", "position_m": [0.0, 0.0, 30.0], "pitch_deg": -90.0,
         "yaw_deg": 0.0, "role": "initial"},
        {"name": "nbv_01", "position_m": [4.0, 2.0, 25.0], "pitch_deg": -45.0,
         "yaw_deg": 90.0, "role": "planned", "step": 1, "fitness": 1234.5, "n_seen": 812}
      ]
    }

``intrinsics`` gives ``width_px``, ``height_px`` and exactly one of ``hfov_deg`` or ``focal_px``
(optionally ``cx_px``, ``cy_px``); a camera may carry its own ``intrinsics`` object that overrides
the default. Where the mesh frame lies on the Earth is ``origin`` when it is local ENU about that
point, or ``frame`` when it is a projected CRS less an offset (an OpenDroneMap mesh's)::

      "frame": {"crs": "EPSG:32632", "offset_m": [590000.0, 5247000.0, 0.0]},

(:class:`~nbvplan.io.frames.MeshFrame`; a file has at most one of them). Positions are metres in
the mesh frame; pitch and yaw follow the
conventions of :mod:`nbvplan.camera`. Keys on a camera other than the documented ones (for example
``n_seen``, ``newly_seen``) are kept, in :attr:`CameraRecord.extra`, and written back unchanged,
so that the planner can store per-view numbers. The JSON Schema of the file ships as
``nbvplan/schemas/cameras.schema.json`` (see :func:`camera_file_schema`); the reader checks more
than the schema can say (unique names, finite numbers).

The CSV file holds poses only, under the header ``name,x,y,z,pitch_deg,yaw_deg``; its intrinsics
and the role of its cameras come from the caller.

Every problem with a file is raised as :class:`~nbvplan.errors.InputError` naming the file and
the field, e.g. ``cameras[3].pitch_deg`` (JSON) or ``line 4.pitch_deg`` (CSV).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from nbvplan.camera import Camera, Intrinsics
from nbvplan.checks import check_number, short_repr
from nbvplan.errors import InputError
from nbvplan.io.atomic import write_text_atomic
from nbvplan.io.frames import GeoOrigin, MeshFrame, as_frame

__all__ = ["ROLES", "CSV_COLUMNS", "GeoOrigin", "MeshFrame", "CameraRecord", "CameraFile",
           "camera_file_schema", "read_camera_file", "write_camera_file"]

ROLES = ("initial", "planned", "candidate")
"""What a camera in a file is: a photo already taken, a view the planner placed, or a
candidate pose for the brute-force optimiser."""

CSV_COLUMNS = ("name", "x", "y", "z", "pitch_deg", "yaw_deg")
"""The CSV header, in this order."""

_CAMERA_KEYS = frozenset({"name", "position_m", "pitch_deg", "yaw_deg", "role", "step",
                          "fitness", "intrinsics"})
_INTRINSICS_KEYS = frozenset({"width_px", "height_px", "hfov_deg", "focal_px", "cx_px", "cy_px"})
_ORIGIN_KEYS = ("lat_deg", "lon_deg", "alt_m")
_FRAME_KEYS = ("crs", "offset_m")
_TOP_LEVEL_KEYS = frozenset({"intrinsics", "origin", "frame", "cameras"})
_MAX_IMAGE_PX = 1_000_000
"""Largest image side the reader accepts; far above any camera, and it keeps the arithmetic on
the size (``width / 2.0``) in float range."""
_MAX_EXTRA_DEPTH = 32
"""Deepest nesting accepted inside an extra value, so that converting, comparing and writing
extra values stays far from Python's recursion limit."""


@dataclass(frozen=True)
class CameraRecord:
    """One camera of a camera file: the camera plus what the file says about it."""

    camera: Camera
    """Pose, intrinsics and name."""
    role: str
    """One of :data:`ROLES`."""
    step: int | None = None
    """For a planned camera, the planning step that placed it (>= 1); optional otherwise."""
    fitness: float | None = None
    """For a planned camera, the fitness of the view when it was placed (finite)."""
    extra: Mapping[str, Any] = field(default_factory=dict, hash=False)
    """Further per-camera values, e.g. ``{"n_seen": 812, "newly_seen": 97}``: the keys of a
    camera in the file other than the documented ones, written back unchanged. Values are JSON
    types (str, int, finite float, bool, None, lists and string-keyed mappings, at most 32
    levels deep); they are stored read-only, so lists come back as tuples and mappings as
    ``MappingProxyType``; numpy scalars become Python numbers. Keys must be strings and must not
    be camera keys (``name``, ``position_m``, ``pitch_deg``, ``yaw_deg``, ``role``, ``step``,
    ``fitness``, ``intrinsics``)."""

    def __post_init__(self) -> None:
        if not isinstance(self.camera, Camera):
            raise InputError("", "camera", f"must be a Camera, got {type(self.camera).__name__}")
        if self.role not in ROLES:
            raise InputError("", "role", f"must be one of {', '.join(ROLES)}; got {self.role!r}")
        if self.step is not None:
            step = _integer(self.step, "", "step")
            if step < 1:
                raise InputError("", "step", f"must be >= 1, got {step}")
            object.__setattr__(self, "step", step)
        if self.fitness is not None:
            object.__setattr__(self, "fitness", check_number("fitness", self.fitness))
        if self.role == "planned":
            for name in ("step", "fitness"):
                if getattr(self, name) is None:
                    raise InputError("", name, "a planned camera needs a step and a fitness")
        if not isinstance(self.extra, Mapping):
            raise InputError("", "extra", f"must be a mapping, got {type(self.extra).__name__}")
        for key in self.extra:
            if key in _CAMERA_KEYS:
                raise InputError("", f"extra.{key}", "is a camera key, not an extra value")
        object.__setattr__(self, "extra", _plain_json(self.extra, "extra"))


@dataclass(frozen=True)
class CameraFile:
    """The content of a camera file."""

    intrinsics: Intrinsics
    """Default intrinsics; cameras whose own intrinsics differ carry an override in the file."""
    cameras: tuple[CameraRecord, ...]
    """At least one camera; names are non-empty and unique."""
    origin: GeoOrigin | None = None
    """The origin of the mesh frame when it is local ENU (None for a projected frame or an
    unknown one); giving it alone makes :attr:`frame` ENU about it."""
    frame: MeshFrame | None = None
    """Where the positions lie on the Earth (:class:`~nbvplan.io.frames.MeshFrame`), when
    known: written as ``origin`` for ENU, as ``frame`` for a projected CRS and its offset."""

    def __post_init__(self) -> None:
        if not isinstance(self.intrinsics, Intrinsics):
            raise InputError("", "intrinsics", "must be an Intrinsics")
        frame = as_frame(self.origin, self.frame)
        object.__setattr__(self, "frame", frame)
        object.__setattr__(self, "origin", frame.origin if frame is not None else None)
        records = tuple(self.cameras)
        if not records:
            raise InputError("", "cameras", "needs at least one camera")
        seen: dict[str, int] = {}
        for index, record in enumerate(records):
            if not isinstance(record, CameraRecord):
                raise InputError("", f"cameras[{index}]", "must be a CameraRecord")
            name = record.camera.name
            if not isinstance(name, str) or not name:
                raise InputError("", f"cameras[{index}].name", "must be a non-empty string")
            if name in seen:
                raise InputError("", f"cameras[{index}].name", f"duplicate name "
                                 f"{short_repr(name)} (first at cameras[{seen[name]}])")
            seen[name] = index
        object.__setattr__(self, "cameras", records)

    def cameras_with_role(self, role: str) -> list[Camera]:
        """The cameras of one role, in file order."""
        if role not in ROLES:
            raise InputError("", "role", f"must be one of {', '.join(ROLES)}; got {role!r}")
        return [record.camera for record in self.cameras if record.role == role]

    def all_cameras(self) -> list[Camera]:
        """Every camera, in file order."""
        return [record.camera for record in self.cameras]


def camera_file_schema() -> dict:
    """The JSON Schema (draft 2020-12) of the JSON camera file, as a dict."""
    text = resources.files("nbvplan").joinpath("schemas/cameras.schema.json").read_text("utf-8")
    return json.loads(text)


def read_camera_file(path: str | os.PathLike, intrinsics: Intrinsics | None = None,
                     role: str = "initial") -> CameraFile:
    """Read a camera file, choosing the format by suffix.

    Parameters
    ----------
    path : a ``.json`` camera file or a ``.csv`` file of poses
    intrinsics : for CSV only (required there): the intrinsics of every camera
    role : for CSV only: the role of every camera, one of :data:`ROLES`; ``planned`` is refused
        because a CSV has no step or fitness

    Raises
    ------
    InputError
        Naming the file and the field, for any problem with the file.
    """
    source = str(path)
    suffix = Path(path).suffix.lower()
    if suffix == ".json":
        return _parse_json(_read_text(path), source)
    if suffix == ".csv":
        if intrinsics is None:
            raise InputError(source, "intrinsics",
                             "a CSV of poses has no intrinsics; pass them to the reader")
        if not isinstance(intrinsics, Intrinsics):
            raise InputError(source, "intrinsics", "must be an Intrinsics")
        if role not in ROLES:
            raise InputError(source, "role", f"must be one of {', '.join(ROLES)}; got {role!r}")
        if role == "planned":
            raise InputError(source, "role",
                             "a CSV has no step or fitness, which planned cameras need")
        return _parse_csv(_read_text(path), source, intrinsics, role)
    raise InputError(source, "suffix", f"unknown camera file type {suffix!r}; use .json or .csv")


def write_camera_file(path: str | os.PathLike, camera_file: CameraFile) -> None:
    """Write a camera file atomically, choosing the format by suffix.

    ``.json`` writes everything (indent 2; floats at full precision, so a read gives back equal
    cameras). ``.csv`` writes the poses only (name, position, pitch, yaw): roles, steps,
    fitness, extra values and the origin are not kept, and every camera must use the file's
    intrinsics.

    Raises
    ------
    InputError
        Unknown suffix, a camera the CSV cannot hold, or the file cannot be written.
    """
    source = str(path)
    if not isinstance(camera_file, CameraFile):
        raise InputError(source, "camera_file", "must be a CameraFile")
    suffix = Path(path).suffix.lower()
    if suffix == ".json":
        try:
            text = json.dumps(_camera_file_to_json(camera_file), indent=2, allow_nan=False) + "\n"
        except ValueError as exc:  # e.g. an int in an extra value beyond the digit limit
            raise InputError(source, "cameras",
                             f"cannot write as JSON ({_one_line(exc)})") from None
    elif suffix == ".csv":
        text = _camera_file_to_csv(camera_file, source)
    else:
        raise InputError(source, "suffix",
                         f"unknown camera file type {suffix!r}; use .json or .csv")
    try:
        write_text_atomic(path, text)
    except UnicodeEncodeError as exc:
        raise InputError(source, "file",
                         f"text cannot be written as UTF-8 ({exc.reason})") from None
    except OSError as exc:
        raise InputError(source, "file", f"cannot write ({exc.strerror or exc})") from None


# --- reading -------------------------------------------------------------------------------


def _read_text(path: str | os.PathLike) -> str:
    source = str(path)
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise InputError(source, "file", f"cannot read ({exc.strerror or exc})") from None
    try:
        # utf-8-sig: tolerate the byte-order mark some Windows editors write.
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(source, "file",
                         f"not UTF-8 text (bad byte at offset {exc.start})") from None


def _parse_json(text: str, source: str) -> CameraFile:
    try:
        document = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(source, "json", f"invalid JSON at line {exc.lineno}, column {exc.colno}: "
                                         f"{exc.msg}") from None
    except RecursionError:
        raise InputError(source, "json", "nested too deeply") from None
    except ValueError as exc:  # e.g. an integer literal beyond Python's digit limit
        raise InputError(source, "json", f"invalid JSON ({_one_line(exc)})") from None
    if not isinstance(document, dict):
        raise InputError(source, "top level",
                         f"must be a JSON object, got {_json_type(document)}")
    unknown = sorted(set(document) - _TOP_LEVEL_KEYS)
    if unknown:
        raise InputError(source, _key(unknown[0]),
                         "unknown key (expected intrinsics, origin, cameras)")
    for key in ("intrinsics", "cameras"):
        if key not in document:
            raise InputError(source, key, "missing")
    default_intrinsics = _parse_intrinsics(document["intrinsics"], source, "intrinsics")
    if "origin" in document and "frame" in document:
        raise InputError(source, "frame", "give origin (local ENU) or frame (a CRS), not both")
    frame = None
    if "origin" in document:
        frame = MeshFrame.enu(_parse_origin(document["origin"], source))
    if "frame" in document:
        frame = _parse_frame(document["frame"], source)
    cameras = document["cameras"]
    if not isinstance(cameras, list):
        raise InputError(source, "cameras", f"must be a list, got {_json_type(cameras)}")
    if not cameras:
        raise InputError(source, "cameras", "is empty; a camera file needs at least one camera")
    records = [_parse_camera(entry, source, f"cameras[{index}]", default_intrinsics)
               for index, entry in enumerate(cameras)]
    return _build(source, lambda: CameraFile(default_intrinsics, tuple(records), frame=frame))


def _check_object(value: object, source: str, where: str, keys) -> None:
    """``value`` is a JSON object whose keys are all among ``keys`` (the first unknown one,
    in sorted order, is named)."""
    if not isinstance(value, dict):
        raise InputError(source, where, f"must be an object, got {_json_type(value)}")
    unknown = sorted(set(value) - set(keys))
    if unknown:
        raise InputError(source, f"{where}.{_key(unknown[0])}", "unknown key")


def _parse_intrinsics(value: object, source: str, where: str) -> Intrinsics:
    _check_object(value, source, where, _INTRINSICS_KEYS)
    for key in ("width_px", "height_px"):
        if key not in value:
            raise InputError(source, f"{where}.{key}", "missing")
    width = _integer(value["width_px"], source, f"{where}.width_px")
    height = _integer(value["height_px"], source, f"{where}.height_px")
    for key, size in (("width_px", width), ("height_px", height)):
        if size > _MAX_IMAGE_PX:
            raise InputError(source, f"{where}.{key}", f"is larger than {_MAX_IMAGE_PX} px")
    has_hfov, has_focal = "hfov_deg" in value, "focal_px" in value
    if has_hfov == has_focal:
        raise InputError(source, f"{where}.hfov_deg",
                         "give exactly one of hfov_deg and focal_px"
                         + (", not both" if has_hfov else ""))
    centre = {key: check_number(f"{where}.{key}", value[key], source=source)
              for key in ("cx_px", "cy_px") if key in value}
    if has_hfov:
        hfov = check_number(f"{where}.hfov_deg", value["hfov_deg"], source=source)

        def build() -> Intrinsics:
            try:
                fov = Intrinsics.from_hfov(width, height, hfov)
            except ZeroDivisionError:  # an angle so small that its tangent underflows to 0
                raise InputError("", "hfov_deg", f"is too small, got {hfov!r}") from None
            # from_hfov takes no principal point: rebuild with the centre the file gives.
            return Intrinsics(width, height, fov.focal_px, **centre)
    else:
        focal = check_number(f"{where}.focal_px", value["focal_px"], source=source)

        def build() -> Intrinsics:
            return Intrinsics(width, height, focal, **centre)
    return _build(source, build, where)


def _parse_origin(value: object, source: str) -> GeoOrigin:
    _check_object(value, source, "origin", _ORIGIN_KEYS)
    numbers = {}
    for key in _ORIGIN_KEYS:
        if key not in value:
            raise InputError(source, f"origin.{key}", "missing")
        numbers[key] = check_number(f"origin.{key}", value[key], source=source)
    return _build(source, lambda: GeoOrigin(**numbers), "origin")


def _parse_frame(value: object, source: str) -> MeshFrame:
    """``{"crs": "EPSG:32632", "offset_m": [x, y, z]}``: a projected mesh frame."""
    _check_object(value, source, "frame", _FRAME_KEYS)
    if not isinstance(value.get("crs"), str):
        raise InputError(source, "frame.crs", "must be a CRS as text, e.g. \"EPSG:32632\"")
    offset = value.get("offset_m", [0.0, 0.0, 0.0])
    if not isinstance(offset, list) or len(offset) not in (2, 3):
        raise InputError(source, "frame.offset_m", "must be 2 or 3 numbers")
    numbers = [check_number(f"frame.offset_m[{i}]", v, source=source)
               for i, v in enumerate(offset)]
    return _build(source, lambda: MeshFrame.projected(value["crs"], numbers), "frame")


def _parse_camera(entry: object, source: str, where: str, default: Intrinsics) -> CameraRecord:
    if not isinstance(entry, dict):
        raise InputError(source, where, f"must be an object, got {_json_type(entry)}")
    for key in ("name", "position_m", "pitch_deg", "yaw_deg", "role"):
        if key not in entry:
            raise InputError(source, f"{where}.{key}", "missing")
    name = entry["name"]
    if not isinstance(name, str) or not name:
        raise InputError(source, f"{where}.name", f"must be a non-empty string, got {name!r}")
    position = entry["position_m"]
    if not isinstance(position, list) or len(position) != 3:
        raise InputError(source, f"{where}.position_m",
                         f"must be a list of 3 numbers [x, y, z], got {short_repr(position)}")
    xyz = tuple(check_number(f"{where}.position_m[{i}]", c, source=source)
                for i, c in enumerate(position))
    pitch = check_number(f"{where}.pitch_deg", entry["pitch_deg"], source=source)
    yaw = check_number(f"{where}.yaw_deg", entry["yaw_deg"], source=source)
    role = entry["role"]
    if not isinstance(role, str) or role not in ROLES:
        raise InputError(source, f"{where}.role",
                         f"must be one of {', '.join(ROLES)}; got {short_repr(role)}")
    intrinsics = default
    if "intrinsics" in entry:
        intrinsics = _parse_intrinsics(entry["intrinsics"], source, f"{where}.intrinsics")
    step = fitness = None
    if "step" in entry:
        step = _integer(entry["step"], source, f"{where}.step")
    if "fitness" in entry:
        fitness = check_number(f"{where}.fitness", entry["fitness"], source=source)
    if role == "planned":
        for key, value in (("step", step), ("fitness", fitness)):
            if value is None:
                raise InputError(source, f"{where}.{key}", "missing; a planned camera needs it")
    extra = {key: value for key, value in entry.items() if key not in _CAMERA_KEYS}
    for key, value in extra.items():
        # Checked here too so that the error names the key where the file has it.
        _build(source, lambda k=key, v=value: _plain_json(v, _key(k)), where)
    camera = _build(source, lambda: Camera(xyz, pitch, yaw, intrinsics, name), where)
    return _build(source, lambda: CameraRecord(camera, role, step, fitness, extra), where)


def _parse_csv(text: str, source: str, intrinsics: Intrinsics, role: str) -> CameraFile:
    reader = csv.reader(io.StringIO(text, newline=""))
    records: list[CameraRecord] = []
    names: dict[str, int] = {}
    header_seen = False
    try:
        for row in reader:
            line = reader.line_num
            cells = [cell.strip() for cell in row]
            if cells in ([], [""]):
                continue
            if not header_seen:
                if tuple(cells) != CSV_COLUMNS:
                    raise InputError(source, f"line {line}",
                                     f"the header must be {','.join(CSV_COLUMNS)}; "
                                     f"got {short_repr(','.join(cells))}")
                header_seen = True
                continue
            if len(cells) != len(CSV_COLUMNS):
                raise InputError(source, f"line {line}",
                                 f"expected {len(CSV_COLUMNS)} columns, got {len(cells)}")
            if cells[0] in names:
                raise InputError(source, f"line {line}.name", f"duplicate name "
                                 f"{short_repr(cells[0])} (first on line {names[cells[0]]})")
            records.append(_csv_record(cells, source, f"line {line}", intrinsics, role))
            names[cells[0]] = line
    except csv.Error as exc:
        raise InputError(source, f"line {reader.line_num}", f"not valid CSV ({exc})") from None
    if not header_seen:
        raise InputError(source, "header", f"missing; the first line must be "
                                           f"{','.join(CSV_COLUMNS)}")
    if not records:
        raise InputError(source, "cameras", "the file has a header but no cameras")
    return _build(source, lambda: CameraFile(intrinsics, tuple(records)))


def _csv_record(cells: list[str], source: str, where: str, intrinsics: Intrinsics,
                role: str) -> CameraRecord:
    name = cells[0]
    if not name:
        raise InputError(source, f"{where}.name", "is empty")
    x, y, z, pitch, yaw = (_csv_number(cell, source, f"{where}.{column}")
                           for cell, column in zip(cells[1:], CSV_COLUMNS[1:], strict=True))
    camera = _build(source, lambda: Camera((x, y, z), pitch, yaw, intrinsics, name), where)
    return _build(source, lambda: CameraRecord(camera, role), where)


def _csv_number(cell: str, source: str, where: str) -> float:
    try:
        value = float(cell)
    except ValueError:
        raise InputError(source, where, f"must be a number, got {short_repr(cell)}") from None
    if not math.isfinite(value):
        raise InputError(source, where, f"must be finite, got {short_repr(cell)}")
    return value


# --- writing -------------------------------------------------------------------------------


def _intrinsics_to_json(intrinsics: Intrinsics) -> dict:
    # focal_px, not hfov_deg: the round trip through an angle would not be exact.
    out: dict[str, Any] = {"width_px": intrinsics.width_px, "height_px": intrinsics.height_px,
                           "focal_px": intrinsics.focal_px}
    if intrinsics.cx_px != intrinsics.width_px / 2.0:
        out["cx_px"] = float(intrinsics.cx_px)
    if intrinsics.cy_px != intrinsics.height_px / 2.0:
        out["cy_px"] = float(intrinsics.cy_px)
    return out


def _camera_file_to_json(camera_file: CameraFile) -> dict:
    document: dict[str, Any] = {"intrinsics": _intrinsics_to_json(camera_file.intrinsics)}
    if camera_file.origin is not None:
        origin = camera_file.origin
        document["origin"] = {"lat_deg": origin.lat_deg, "lon_deg": origin.lon_deg,
                              "alt_m": origin.alt_m}
    elif camera_file.frame is not None:
        document["frame"] = {"crs": camera_file.frame.crs,
                             "offset_m": list(camera_file.frame.offset_m)}
    cameras = []
    for record in camera_file.cameras:
        camera = record.camera
        entry: dict[str, Any] = {"name": camera.name, "position_m": list(camera.position_m),
                                 "pitch_deg": camera.pitch_deg, "yaw_deg": camera.yaw_deg,
                                 "role": record.role}
        if record.step is not None:
            entry["step"] = record.step
        if record.fitness is not None:
            entry["fitness"] = record.fitness
        if camera.intrinsics != camera_file.intrinsics:
            entry["intrinsics"] = _intrinsics_to_json(camera.intrinsics)
        entry.update(_thaw(record.extra))
        cameras.append(entry)
    document["cameras"] = cameras
    return document


def _camera_file_to_csv(camera_file: CameraFile, source: str) -> str:
    buffer = io.StringIO(newline="")
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for index, record in enumerate(camera_file.cameras):
        camera = record.camera
        if camera.intrinsics != camera_file.intrinsics:
            raise InputError(source, f"cameras[{index}].intrinsics",
                             "differs from the file's; a CSV has one set of intrinsics "
                             "(write .json instead)")
        # repr: the shortest text that reads back to the same float.
        writer.writerow([camera.name, *(repr(c) for c in camera.position_m),
                         repr(camera.pitch_deg), repr(camera.yaw_deg)])
    return buffer.getvalue()


# --- values --------------------------------------------------------------------------------


def _build(source: str, make, where: str = ""):
    """Call a validating constructor; re-raise its InputError with the file and full field."""
    try:
        return make()
    except InputError as exc:
        inner = exc.field
        if where and inner:
            inner = f"{where}.{inner}"
        raise InputError(source, inner or where, exc.message) from None


def _integer(value: object, source: str, where: str) -> int:
    """``value`` as an int; an integral float (``640.0``) counts, as in JSON Schema."""
    if isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_):
        return int(value)
    if isinstance(value, float | np.floating) and math.isfinite(value) and value == int(value):
        return int(value)
    raise InputError(source, where, f"must be an integer, got {short_repr(value)}")


def _plain_json(value: object, where: str, depth: int = 0) -> object:
    """A read-only copy of ``value`` in JSON types (lists -> tuples, dicts -> mapping proxies).

    The depth limit bounds the recursion, so no input can exhaust the stack.
    """
    if depth > _MAX_EXTRA_DEPTH:
        raise InputError("", where, f"nested deeper than {_MAX_EXTRA_DEPTH} levels")
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return check_number(where, value)
    if isinstance(value, list | tuple):
        return tuple(_plain_json(item, f"{where}[{i}]", depth + 1) for i, item in enumerate(value))
    if isinstance(value, Mapping):
        for key in value:
            if not isinstance(key, str):
                raise InputError("", where, f"keys must be strings, got {key!r}")
        return MappingProxyType({key: _plain_json(item, f"{where}.{_key(key)}", depth + 1)
                                 for key, item in value.items()})
    raise InputError("", where, f"is not a JSON value ({type(value).__name__})")


def _thaw(value: object) -> object:
    """Frozen extra values back to lists and dicts for ``json.dumps``."""
    if isinstance(value, tuple):
        return [_thaw(item) for item in value]
    if isinstance(value, Mapping):
        return {key: _thaw(item) for key, item in value.items()}
    return value


def _json_type(value: object) -> str:
    names = {dict: "an object", list: "a list", str: "a string", bool: "a boolean",
             int: "a number", float: "a number", type(None): "null"}
    return names.get(type(value), type(value).__name__)




def _key(key: str) -> str:
    """A JSON key as it may appear in a field path: plain keys as they are, others quoted."""
    return key if re.fullmatch(r"[A-Za-z0-9_$-]{1,40}", key) else short_repr(key)


def _one_line(exc: BaseException) -> str:
    lines = str(exc).splitlines()
    return short_repr(lines[0] if lines else type(exc).__name__, 120).strip("'\"")
