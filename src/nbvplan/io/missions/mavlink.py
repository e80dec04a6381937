"""MAVLink missions: the QGroundControl ``.plan`` (JSON) and the plain-text ``QGC WPL 110``.

Both are written from one list of mission items:

1. ``MAV_CMD_NAV_TAKEOFF`` (22) at home, up to the climb point's altitude;
2. ``MAV_CMD_DO_CHANGE_SPEED`` (178): ground speed = the cruise speed the flight time assumes;
3. the climb point as ``MAV_CMD_NAV_WAYPOINT`` (16), then per view: the gimbal pitch
   (``MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW`` (1000) for PX4, ``MAV_CMD_DO_MOUNT_CONTROL`` (205) for
   ArduPilot) *before* the waypoint, so that the gimbal turns during the leg;
   ``MAV_CMD_NAV_WAYPOINT`` with the hold time (gimbal settle + hover) in param1 and the compass
   heading in param4; ``MAV_CMD_IMAGE_START_CAPTURE`` (2000) for exactly one photo, its
   sequence number in param4 counting from 1;
4. the climb point again (so that the return leg flown is the one checked), then
   ``MAV_CMD_NAV_RETURN_TO_LAUNCH`` (20) or ``MAV_CMD_NAV_LAND`` (21) at home.

Altitudes: frame 3 (``MAV_FRAME_GLOBAL_RELATIVE_ALT``, metres above home) in the relative mode,
frame 0 (``MAV_FRAME_GLOBAL``, metres above mean sea level) in the AMSL mode; the ``.plan`` also
gives QGC's ``AltitudeMode`` (1 relative, 2 absolute) per item and ``globalPlanAltitudeMode``.
Commands without a position use frame 2 (``MAV_FRAME_MISSION``). NaN parameters ("not set") are
``null`` in the ``.plan``, as QGroundControl writes them, and ``nan`` in the text file.

The gimbal manager command locks roll and pitch to the horizon (flags 3) and leaves yaw
following the vehicle (param2 = 0), so the vehicle's heading aims the camera.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

from nbvplan.errors import InputError
from nbvplan.io.missions.common import Mission

AUTOPILOTS = ("px4", "ardupilot")
FIRMWARE_TYPE = {"px4": 12, "ardupilot": 3}
"""QGroundControl's ``firmwareType``: MAV_AUTOPILOT_PX4 = 12, MAV_AUTOPILOT_ARDUPILOTMEGA = 3."""
FINISH_ACTIONS = ("rtl", "land")

NAV_WAYPOINT, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF = 16, 20, 21, 22
DO_CHANGE_SPEED, DO_MOUNT_CONTROL = 178, 205
DO_GIMBAL_MANAGER_PITCHYAW, IMAGE_START_CAPTURE = 1000, 2000
FRAME_GLOBAL, FRAME_MISSION, FRAME_GLOBAL_RELATIVE_ALT = 0, 2, 3
VEHICLE_TYPE_QUADROTOR = 2

_GIMBAL_LOCK_ROLL_AND_PITCH = 1 | 2
"""GIMBAL_MANAGER_FLAGS_ROLL_LOCK | GIMBAL_MANAGER_FLAGS_PITCH_LOCK: angles against the horizon."""
_MOUNT_MODE_MAVLINK_TARGETING = 2
_SPEED_TYPE_GROUND = 1
_NAN = math.nan


@dataclass(frozen=True)
class MissionItem:
    """One MAVLink mission item: a command with its frame and seven parameters."""

    command: int
    frame: int
    params: tuple[float, float, float, float, float, float, float]

    @property
    def has_position(self) -> bool:
        return self.frame != FRAME_MISSION


def mission_items(mission: Mission, autopilot: str = "px4",
                  finish: str = "rtl") -> list[MissionItem]:
    """The items after home, in order (see the module docstring).

    Raises
    ------
    InputError
        An unknown ``autopilot`` or ``finish``.
    """
    if autopilot not in AUTOPILOTS:
        raise InputError("", "autopilot", f"must be one of {', '.join(AUTOPILOTS)}; "
                         f"got {autopilot!r}")
    if finish not in FINISH_ACTIONS:
        raise InputError("", "finish", f"must be one of {', '.join(FINISH_ACTIONS)}; "
                         f"got {finish!r}")
    frame = FRAME_GLOBAL_RELATIVE_ALT if mission.altitude == "relative" else FRAME_GLOBAL
    flight = mission.flight
    items = [
        MissionItem(NAV_TAKEOFF, frame, (0.0, 0.0, 0.0, _NAN, mission.home_lat_deg,
                                         mission.home_lon_deg, mission.takeoff_altitude_m)),
        MissionItem(DO_CHANGE_SPEED, FRAME_MISSION,
                    (_SPEED_TYPE_GROUND, flight.cruise_speed_m_s, -1.0, 0.0, 0.0, 0.0, 0.0)),
    ]
    photo = 0
    hold_s = flight.gimbal_settle_s + flight.hover_per_photo_s
    for waypoint in mission.waypoints:
        if waypoint.takes_photo:
            items.append(_gimbal_item(waypoint.pitch_deg, autopilot))
        items.append(MissionItem(NAV_WAYPOINT, frame, (
            hold_s if waypoint.takes_photo else 0.0, 0.0, 0.0, waypoint.heading_deg,
            waypoint.lat_deg, waypoint.lon_deg, waypoint.altitude_m)))
        if waypoint.takes_photo:
            photo += 1
            items.append(MissionItem(IMAGE_START_CAPTURE, FRAME_MISSION,
                                     (0.0, 0.0, 1.0, float(photo), 0.0, 0.0, 0.0)))
    if finish == "rtl":
        items.append(MissionItem(NAV_RETURN_TO_LAUNCH, FRAME_MISSION, (0.0,) * 7))
    else:
        items.append(MissionItem(NAV_LAND, frame, (0.0, 0.0, 0.0, _NAN, mission.home_lat_deg,
                                                   mission.home_lon_deg,
                                                   mission.home_altitude_m)))
    return items


def _gimbal_item(pitch_deg: float, autopilot: str) -> MissionItem:
    if autopilot == "px4":
        return MissionItem(DO_GIMBAL_MANAGER_PITCHYAW, FRAME_MISSION,
                           (pitch_deg, 0.0, _NAN, _NAN, float(_GIMBAL_LOCK_ROLL_AND_PITCH),
                            0.0, 0.0))
    return MissionItem(DO_MOUNT_CONTROL, FRAME_MISSION,
                       (pitch_deg, 0.0, 0.0, 0.0, 0.0, 0.0, float(_MOUNT_MODE_MAVLINK_TARGETING)))


def qgc_plan_json(mission: Mission, autopilot: str = "px4", finish: str = "rtl") -> str:
    """The mission as a QGroundControl ``.plan`` file (JSON text)."""
    relative = mission.altitude == "relative"
    items = []
    for jump_id, item in enumerate(mission_items(mission, autopilot, finish), start=1):
        entry = {"type": "SimpleItem", "autoContinue": True, "command": item.command,
                 "doJumpId": jump_id, "frame": item.frame,
                 "params": [None if math.isnan(p) else p for p in item.params]}
        if item.has_position:
            entry.update({"Altitude": item.params[6], "AltitudeMode": 1 if relative else 2,
                          "AMSLAltAboveTerrain": None})
        items.append(entry)
    document = {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "mission": {
            "version": 2,
            "firmwareType": FIRMWARE_TYPE[autopilot],
            "vehicleType": VEHICLE_TYPE_QUADROTOR,
            "cruiseSpeed": mission.flight.cruise_speed_m_s,
            "hoverSpeed": mission.flight.cruise_speed_m_s,
            "globalPlanAltitudeMode": 1 if relative else 2,
            # QGroundControl's home altitude is always above mean sea level.
            "plannedHomePosition": [mission.home_lat_deg, mission.home_lon_deg,
                                    mission.home_height_m],
            "items": items,
        },
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
    }
    return json.dumps(document, indent=2, allow_nan=False) + "\n"


def wpl_text(mission: Mission, autopilot: str = "px4", finish: str = "rtl") -> str:
    """The mission as a ``QGC WPL 110`` text file: tab-separated, row 0 = home (AMSL)."""
    home = MissionItem(NAV_WAYPOINT, FRAME_GLOBAL, (0.0, 0.0, 0.0, 0.0, mission.home_lat_deg,
                                                    mission.home_lon_deg, mission.home_height_m))
    lines = ["QGC WPL 110"]
    for index, item in enumerate([home, *mission_items(mission, autopilot, finish)]):
        current = 1 if index == 0 else 0
        # repr: the shortest text that reads back to the same float ("nan" for not set).
        fields = [str(index), str(current), str(item.frame), str(item.command),
                  *(repr(float(p)) for p in item.params), "1"]
        lines.append("\t".join(fields))
    return "\n".join(lines) + "\n"
