"""Litchi CSV, as Litchi Mission Hub imports and exports it.

One row per waypoint under the Mission Hub header: position, altitude, heading, curve size 0
(stop at every waypoint), gimbal mode 2 (interpolate: the pitch is reached on arrival), gimbal
pitch, fifteen action slots (the first is 1 = take photo at a view, -1 = none), altitude mode 0,
speed, no point of interest, no interval photos.

Altitudes: Litchi's ``altitudemode`` 0 means metres above the take-off point, the only mode it
shares with us (1 is above ground, from its own terrain data); an AMSL mission is refused.
"""

from __future__ import annotations

import csv
import io

from nbvplan.errors import InputError
from nbvplan.io.missions.common import Mission

ACTION_SLOTS = 15
HEADER = (
    "latitude", "longitude", "altitude(m)", "heading(deg)", "curvesize(m)", "rotationdir",
    "gimbalmode", "gimbalpitchangle",
    *(name for slot in range(1, ACTION_SLOTS + 1)
      for name in (f"actiontype{slot}", f"actionparam{slot}")),
    "altitudemode", "speed(m/s)", "poi_latitude", "poi_longitude", "poi_altitude(m)",
    "poi_altitudemode", "photo_timeinterval", "photo_distinterval",
)
"""The Litchi Mission Hub CSV header, in order."""

ACTION_NONE, ACTION_TAKE_PHOTO = -1, 1
GIMBAL_INTERPOLATE = 2
ALTITUDE_ABOVE_TAKEOFF = 0


def litchi_csv(mission: Mission) -> str:
    """The mission as Litchi CSV text.

    Raises
    ------
    InputError
        An AMSL mission (Litchi has no such altitude mode).
    """
    if mission.altitude != "relative":
        raise InputError("", "altitude", "Litchi CSV has altitudes relative to the take-off "
                         "point only")
    buffer = io.StringIO(newline="")
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(HEADER)
    for waypoint in mission.waypoints:
        first_action = ACTION_TAKE_PHOTO if waypoint.takes_photo else ACTION_NONE
        actions = [first_action, 0] + [ACTION_NONE, 0] * (ACTION_SLOTS - 1)
        # repr: the shortest text that reads back to the same float.
        writer.writerow([
            repr(waypoint.lat_deg), repr(waypoint.lon_deg), repr(waypoint.altitude_m),
            repr(waypoint.heading_deg), 0, 0, GIMBAL_INTERPOLATE, repr(waypoint.pitch_deg),
            *actions, ALTITUDE_ABOVE_TAKEOFF, repr(mission.flight.cruise_speed_m_s),
            0, 0, 0, 0, -1, -1])
    return buffer.getvalue()
