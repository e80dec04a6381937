"""Flyable missions from a planned route: QGroundControl, MAVLink text, DJI WPML, Litchi, maps.

Build a :class:`~nbvplan.io.missions.common.Mission` with
:func:`~nbvplan.io.missions.common.build_mission`, then write it with :func:`write_mission`
(atomically) or render it with :func:`render_mission`. One module per family of formats:
:mod:`.mavlink` (``qgc``, ``wpl``), :mod:`.dji` (``wpml``), :mod:`.litchi` (``litchi``) and
:mod:`.maps` (``kml``, ``geojson``).
"""

from __future__ import annotations

import os

from nbvplan.errors import InputError
from nbvplan.io.atomic import write_bytes_atomic
from nbvplan.io.missions.common import (
    ALTITUDE_MODES,
    Mission,
    MissionWaypoint,
    build_mission,
    camera_footprint_w,
    compass_heading_deg,
    geodetic_from_enu,
    signed_heading_deg,
)
from nbvplan.io.missions.dji import DRONES, wpml_kmz_bytes
from nbvplan.io.missions.litchi import litchi_csv
from nbvplan.io.missions.maps import geojson_text, kml_text
from nbvplan.io.missions.mavlink import AUTOPILOTS, PHOTO_COMMANDS, qgc_plan_json, wpl_text

FORMATS = ("qgc", "wpl", "wpml", "litchi", "kml", "geojson")
"""The mission formats, by their ``--format`` names."""

ALTITUDES_BY_FORMAT = {"qgc": ALTITUDE_MODES, "wpl": ALTITUDE_MODES, "wpml": ("relative",),
                       "litchi": ("relative",), "kml": ALTITUDE_MODES,
                       "geojson": ALTITUDE_MODES}
"""The altitude modes each format can state faithfully (see each writer's module)."""

SUFFIXES = {"qgc": ".plan", "wpl": ".waypoints", "wpml": ".kmz", "litchi": ".csv",
            "kml": ".kml", "geojson": ".geojson"}
"""The usual file suffix of each format."""

__all__ = [
    "ALTITUDES_BY_FORMAT", "ALTITUDE_MODES", "AUTOPILOTS", "DRONES", "FORMATS", "Mission",
    "MissionWaypoint", "PHOTO_COMMANDS", "SUFFIXES", "build_mission", "camera_footprint_w",
    "compass_heading_deg", "geodetic_from_enu", "geojson_text", "kml_text", "litchi_csv",
    "qgc_plan_json", "render_mission", "signed_heading_deg", "wpl_text", "wpml_kmz_bytes",
    "write_mission",
]


def render_mission(mission: Mission, fmt: str, autopilot: str = "px4",
                   drone: str = "m3e", photo_command: str = "image-start-capture") -> bytes:
    """The file content of ``mission`` in format ``fmt`` (one of :data:`FORMATS`).

    ``autopilot`` and ``photo_command`` (one of :data:`PHOTO_COMMANDS`) apply to ``qgc`` and
    ``wpl``, ``drone`` to ``wpml``.

    Raises
    ------
    InputError
        An unknown format, or an altitude mode the format cannot state.
    """
    if fmt not in FORMATS:
        raise InputError("", "format", f"must be one of {', '.join(FORMATS)}; got {fmt!r}")
    if mission.altitude not in ALTITUDES_BY_FORMAT[fmt]:
        raise InputError("", "altitude", f"{fmt} takes {' or '.join(ALTITUDES_BY_FORMAT[fmt])} "
                         f"altitudes, not {mission.altitude}")
    if fmt == "qgc":
        return qgc_plan_json(mission, autopilot, photo_command=photo_command).encode("utf-8")
    if fmt == "wpl":
        return wpl_text(mission, autopilot, photo_command=photo_command).encode("utf-8")
    if fmt == "wpml":
        return wpml_kmz_bytes(mission, drone)
    if fmt == "litchi":
        return litchi_csv(mission).encode("utf-8")
    if fmt == "kml":
        return kml_text(mission).encode("utf-8")
    return geojson_text(mission).encode("utf-8")


def write_mission(path: str | os.PathLike, mission: Mission, fmt: str, autopilot: str = "px4",
                  drone: str = "m3e", photo_command: str = "image-start-capture") -> None:
    """Write ``mission`` to ``path`` in format ``fmt``, atomically (see :func:`render_mission`)."""
    write_bytes_atomic(path, render_mission(mission, fmt, autopilot, drone, photo_command))
