"""Agisoft Metashape camera XML (File > Export > Export Cameras) -> our cameras.

The parts read, under ``<document><chunk>``:

- ``<sensors><sensor id type="frame">`` with ``<calibration>`` (the ``adjusted`` one when there
  are several): ``<resolution width height>``, ``<f>`` in pixels, ``<cx>``/``<cy>`` as offsets
  of the principal point from the image centre, ``<b1>`` (so fx = f + b1, fy = f); skew and
  lens distortion are ignored (one warning per file). Other sensor types (fisheye, spherical)
  are not pinholes: their cameras are left out.
- ``<cameras>`` (also inside ``<group>``): ``<camera id sensor_id component_id label>`` with
  ``<transform>``, 16 numbers row by row, the camera-to-component (or -chunk) 4x4 matrix;
  Metashape's camera axes are OpenCV's (x right, y down, z forward). Cameras without a
  transform were not aligned and are left out.
- ``<components><component id><transform>`` (Metashape 1.6 and later) and the chunk's own
  ``<transform>``: similarities ``x -> scale * R x + t`` (``<rotation>`` 9 numbers,
  ``<translation>``, ``<scale>``), component -> chunk and chunk -> world.
- ``<reference>``: the chunk's coordinate system. A georeferenced chunk (any system but
  ``LOCAL_CS``) has its world in Earth-centred (ECEF) metres; the cameras are then put in the
  given mesh frame (``frame``, or local ENU about ``origin``), else in local ENU about the
  first camera's position, which becomes the file's origin. A local chunk's world is taken as
  ours, and a given frame is recorded.

Only the first chunk is read. The XML is parsed with defusedxml and any DTD is refused.
"""

from __future__ import annotations

import os
from collections import Counter
from xml.etree.ElementTree import Element

import numpy as np

from nbvplan.camera import Intrinsics
from nbvplan.errors import InputError
from nbvplan.io.camera_conversion import (
    DISTORTION_IGNORED,
    ConversionNotes,
    camera_file_from,
    located,
    nearest_rotation,
    pinhole_focal_px,
    roll_free_cameras,
    warn_skipped,
)
from nbvplan.io.cameras import CameraFile
from nbvplan.io.frames import GeoOrigin, MeshFrame, as_frame, geodetic_from_ecef
from nbvplan.io.xml_files import read_xml_root

LOCAL_REFERENCES = ("LOCAL_CS", "ENGCRS", "LOCAL")
"""Starts of a chunk ``<reference>`` that mean a local, not Earth-centred, world."""

EARTH_RADIUS_RANGE_M = (6.2e6, 6.5e6)
"""Distances from the Earth's centre accepted for camera centres of a georeferenced chunk."""

_DISTORTION_TAGS = ("b2", "k1", "k2", "k3", "k4", "p1", "p2", "p3", "p4")


def read_metashape(path: str | os.PathLike, *, role: str = "initial",
                   origin: GeoOrigin | None = None, frame: MeshFrame | None = None
                   ) -> CameraFile:
    """Read a Metashape camera XML into a camera file (frames: see the module docstring).

    Raises
    ------
    InputError
        Naming the file and the element for malformed XML (a DTD included), a chunk without
        sensors or cameras, or when no camera is usable; single unusable cameras are left out
        with a warning.
    """
    source = str(path)
    chunk = _first_chunk(path)
    notes = ConversionNotes(source)
    sensors = _sensors(chunk, notes)
    to_component = {c.get("id"): _similarity(c.find("transform"), source,
                                             f"component {c.get('id')}")
                    for c in chunk.iterfind("components/component")}
    chunk_transform = _similarity(chunk.find("transform"), source, "chunk.transform")
    cameras_element = chunk.find("cameras")
    if cameras_element is None:
        raise InputError(source, "chunk.cameras", "missing")

    names, centers, rotations, intrinsics = [], [], [], []
    unusable: Counter[str] = Counter()
    for camera in cameras_element.iter("camera"):
        name = camera.get("label") or f"camera_{camera.get('id')}"
        where = f"camera {name}"
        sensor = sensors.get(camera.get("sensor_id"))
        if isinstance(sensor, InputError):
            unusable[camera.get("sensor_id")] += 1
            continue
        try:
            if sensor is None:
                raise InputError("", "sensor_id", f"unknown sensor {camera.get('sensor_id')!r}")
            if camera.find("transform") is None:
                raise InputError("", "transform", "missing (the camera was not aligned)")
            matrix = _numbers(camera.find("transform"), 16, "transform").reshape(4, 4)
            rotation = nearest_rotation(matrix[:3, :3])
            center = matrix[:3, 3]
            for similarity in (to_component.get(camera.get("component_id")), chunk_transform):
                if similarity is not None:
                    scale, turn, shift = similarity
                    rotation, center = turn @ rotation, scale * (turn @ center) + shift
        except InputError as error:
            warn_skipped(located(error, source, where))
            continue
        names.append(name)
        centers.append(center)
        rotations.append(rotation)
        intrinsics.append(sensor)
    for sensor_id, count in unusable.items():
        warn_skipped(sensors[sensor_id], count)
    if not names:
        raise InputError(source, "chunk.cameras", "no usable camera (see the warnings)")

    # In the chunk's frame: Earth-centred (ECEF) metres when the chunk is georeferenced.
    centers_chunk, rotations_chunk = np.array(centers), np.array(rotations)
    centers_w, rotations_w = centers_chunk, rotations_chunk
    file_frame = frame if frame is not None else as_frame(origin)
    if _is_georeferenced(chunk):
        radii = np.linalg.norm(centers_chunk, axis=1)
        if not ((radii > EARTH_RADIUS_RANGE_M[0]) & (radii < EARTH_RADIUS_RANGE_M[1])).all():
            raise InputError(source, "chunk.reference", "georeferenced, but the camera centres "
                             "are not near the Earth's surface (Earth-centred metres expected)")
        if file_frame is None:
            lat, lon, alt = geodetic_from_ecef(centers_chunk[:1])
            file_frame = MeshFrame.enu(GeoOrigin(float(lat[0]), float(lon[0]), float(alt[0])))
        try:
            centers_w, rotations_w = file_frame.local_from_ecef(centers_chunk, rotations_chunk)
        except InputError as error:
            raise InputError(source, "chunk.cameras", f"cannot put the cameras in "
                             f"{file_frame.describe()}: {error.message}") from None
    cameras = roll_free_cameras(names, centers_w, rotations_w, intrinsics, source)
    notes.report()
    return camera_file_from(cameras, role, file_frame, source)


def _first_chunk(path: str | os.PathLike) -> Element:
    source = str(path)
    root = read_xml_root(path)
    chunks = root.findall("chunk") if root.tag == "document" else []
    if not chunks:
        raise InputError(source, "document.chunk",
                         "missing: not a Metashape camera export (<document><chunk>)")
    others = sum(len(list(c.iter("camera"))) for c in chunks[1:])
    if others:
        warn_skipped(InputError(source, "document.chunk", f"only the first of {len(chunks)} "
                                "chunks is read (each chunk has a frame of its own)"), others)
    return chunks[0]


def _sensors(chunk: Element, notes: ConversionNotes
             ) -> dict[str | None, Intrinsics | InputError]:
    """Sensor id -> our pinhole, or why its cameras cannot be used."""
    sensors: dict[str | None, Intrinsics | InputError] = {}
    for sensor in chunk.iterfind("sensors/sensor"):
        try:
            sensors[sensor.get("id")] = _pinhole(sensor, notes)
        except InputError as error:
            sensors[sensor.get("id")] = located(error, notes.source, f"sensor {sensor.get('id')}")
            continue
        calibration = _calibration(sensor)
        if any(_is_nonzero(calibration.findtext(tag)) for tag in _DISTORTION_TAGS):
            notes.add(DISTORTION_IGNORED, "sensor")
    if not sensors:
        raise InputError(notes.source, "chunk.sensors", "missing: no sensor (camera model)")
    return sensors


def _calibration(sensor: Element) -> Element | None:
    calibrations = sensor.findall("calibration")
    adjusted = [c for c in calibrations if c.get("class") == "adjusted"]
    return (adjusted or calibrations or [None])[0]


def _pinhole(sensor: Element, notes: ConversionNotes) -> Intrinsics:
    kind = sensor.get("type", "frame")
    if kind != "frame":
        raise InputError("", "type", f"{kind[:20]!r} sensors are not pinholes")
    calibration = _calibration(sensor)
    if calibration is None:
        raise InputError("", "calibration", "missing (the sensor was never calibrated)")
    resolution = calibration.find("resolution")
    if resolution is None:
        resolution = sensor.find("resolution")
    if resolution is None:
        raise InputError("", "resolution", "missing")
    width = _whole(resolution.get("width"), "resolution.width")
    height = _whole(resolution.get("height"), "resolution.height")
    f = _number(calibration.findtext("f"), "calibration.f")
    b1 = _number(calibration.findtext("b1") or "0", "calibration.b1")
    cx = _number(calibration.findtext("cx") or "0", "calibration.cx")
    cy = _number(calibration.findtext("cy") or "0", "calibration.cy")
    focal = pinhole_focal_px(f + b1, f, notes, "sensor")
    return Intrinsics(width, height, focal, width / 2.0 + cx, height / 2.0 + cy)


def _similarity(transform: Element | None, source: str, where: str
                ) -> tuple[float, np.ndarray, np.ndarray] | None:
    """(scale, (3, 3) rotation, (3,) translation) of ``x -> scale * R x + t``, or None."""
    if transform is None:
        return None
    try:
        rotation = (nearest_rotation(_numbers(transform.find("rotation"), 9, "rotation")
                                     .reshape(3, 3))
                    if transform.find("rotation") is not None else np.eye(3))
        translation = (_numbers(transform.find("translation"), 3, "translation")
                       if transform.find("translation") is not None else np.zeros(3))
        scale = (_number(transform.findtext("scale"), "scale")
                 if transform.find("scale") is not None else 1.0)
    except InputError as error:
        raise located(error, source, where) from None
    if scale <= 0:
        raise InputError(source, f"{where}.scale", f"must be > 0, got {scale!r}")
    return scale, rotation, translation


def _is_georeferenced(chunk: Element) -> bool:
    reference = (chunk.findtext("reference") or "").strip()
    return bool(reference) and not reference.upper().startswith(LOCAL_REFERENCES)


def _numbers(element: Element | None, count: int, field: str) -> np.ndarray:
    text = element.text if element is not None else None
    parts = (text or "").split()
    if len(parts) != count:
        raise InputError("", field, f"expected {count} numbers, got {len(parts)}")
    return np.array([_number(p, field) for p in parts])


def _number(text: str | None, field: str) -> float:
    try:
        value = float((text or "").strip())
    except ValueError:
        raise InputError("", field, f"not a number: {(text or '')[:30]!r}") from None
    if not np.isfinite(value):
        raise InputError("", field, f"must be finite, got {text[:30]!r}")
    return value


def _is_nonzero(text: str | None) -> bool:
    """Whether an optional coefficient is present and not 0 (unreadable counts as present)."""
    try:
        return float((text or "0").strip() or "0") != 0.0
    except ValueError:
        return True


def _whole(text: str | None, field: str) -> int:
    value = _number(text, field)
    if value != int(value) or value <= 0:
        raise InputError("", field, f"must be a whole number > 0, got {text!r}")
    return int(value)

