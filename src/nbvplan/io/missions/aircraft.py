"""What the aircraft (or the app flying it) accepts: gimbal pitch range, speed, waypoint count and
spacing, per mission format, and the check every mission passes before it is written.

Each format has a default :class:`AircraftLimits` (:func:`nbvplan.io.missions.default_limits`):

- ``wpml``: the ``--drone-model`` (:data:`nbvplan.io.missions.dji.DRONES`), with its gimbal's
  pitch range as DJI states it: the Mavic 3 Enterprise -90 to +35 degrees (DJI WPML, "Common
  Elements", ``orientedShoot``: "M3E/M3T: [-90, 35]"), the M30 and the H20 on the M300/M350 RTK
  -120 to +45 (the same table for the M30, ``accurateShoot`` for the M300/M350; DJI Payload SDK,
  "Gimbal Management", limit angles: M30 (-120, 45), H20 upright (-120, 45)); at most 65536
  waypoints (``wpml:index`` is "[0, 65535]", template.kml), 15 m/s (DJI Pilot 2's waypoint
  speed range, 1 to 15 m/s; WPML's tables say only "(0, the maximum flight speed]"); no minimum
  spacing is documented.
- ``litchi``: :data:`LITCHI`: Litchi flies DJI Mobile SDK waypoint missions, whose limits are
  DJI's (Mobile SDK, ``DJIWaypoint``, ``DJIWaypointMission``): gimbal pitch -90 to 0 (the SDK's
  waypoint gimbal range: nothing above the horizon), 2 to 99 waypoints (Litchi chains longer
  missions in flight, and each chained upload needs the radio link: refused here), 15 m/s
  (``autoFlightSpeed`` "[-15, 15] m/s"), adjacent waypoints 0.5 to 2000 m apart in three
  dimensions ("A waypoint will only be valid if the distance (in three dimensions) between two
  adjacent waypoints is in range [0.5, 2000] meters").
- ``qgc``, ``wpl``: :data:`MAVLINK`, a generic gimbal of -90 to +20 degrees: ArduPilot's default
  mount limits (``MNT1_PITCH_MIN`` -90, ``MNT1_PITCH_MAX`` 20, AP_Mount_Params), which it
  enforces by holding a command beyond them at the limit; PX4 leaves the range to the gimbal
  device and documents no default. Nadir, which every survey gimbal reaches, is in it; a gimbal
  that tilts further up takes ``--gimbal-pitch-range``. Speed and waypoint count are the
  autopilot's parameters, not the format's: not checked.
- ``kml``, ``geojson``: :data:`MAP`: maps are not flown; no limit.

``--gimbal-pitch-range MIN,MAX`` replaces the pitch range of any of them
(:meth:`AircraftLimits.with_pitch_range`). A view outside the range is refused with one line
naming it, or clamped to the nearest limit where the user asks (``--clamp-gimbal``,
:meth:`AircraftLimits.clamped_pitch_deg`: the run clamps the camera before the mission is built,
so that its footprint is the clamped view's).

Pitch is our convention (docs/architecture.md): 0 horizon, -90 nadir, degrees; speeds m/s,
distances metres in the mesh frame.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from nbvplan.checks import check_interval
from nbvplan.errors import InputError
from nbvplan.io.missions.common import Mission


@dataclass(frozen=True)
class AircraftLimits:
    """What one aircraft, gimbal or app accepts in a mission; None: not documented, not checked."""

    label: str
    """Who the limits are, in words, e.g. ``Mavic 3 Enterprise``."""
    gimbal_pitch_deg: tuple[float, float]
    """(lowest, highest) gimbal pitch, degrees: 0 horizon, -90 nadir."""
    max_speed_m_s: float | None = None
    """Fastest waypoint speed."""
    max_waypoints: int | None = None
    """Most waypoints in one mission, the climb points included."""
    min_spacing_m: float | None = None
    """Shortest 3D distance between consecutive waypoints."""
    max_spacing_m: float | None = None
    """Longest 3D distance between consecutive waypoints."""
    source: str = ""
    """Where the numbers come from."""
    gimbal_given: bool = False
    """The pitch range was given (:meth:`with_pitch_range`), not the aircraft's own."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "gimbal_pitch_deg", check_interval(
            "gimbal_pitch_deg", self.gimbal_pitch_deg, -180.0, 180.0))

    def with_pitch_range(self, pitch_deg: tuple[float, float]) -> AircraftLimits:
        """The same limits with another gimbal pitch range (``--gimbal-pitch-range``)."""
        low, high = check_interval("gimbal_pitch_range_deg", pitch_deg, -180.0, 180.0)
        return dataclasses.replace(self, gimbal_pitch_deg=(low, high), gimbal_given=True)

    def describe_gimbal(self) -> str:
        """The gimbal's range in words, e.g. ``the Mavic 3 Enterprise's gimbal, -90..+35 deg``."""
        whose = "the gimbal as given" if self.gimbal_given else f"the {self.label}'s gimbal"
        return f"{whose}, {self.gimbal_pitch_deg[0]:+g}..{self.gimbal_pitch_deg[1]:+g} deg"

    def pitch_problem(self, pitch_deg: float) -> str | None:
        """None if a view's pitch (degrees) is within the gimbal's range, else what is wrong."""
        low, high = self.gimbal_pitch_deg
        if low <= pitch_deg <= high:
            return None
        return f"pitched {pitch_deg:+g} deg, outside {self.describe_gimbal()}"

    def clamped_pitch_deg(self, pitch_deg: float) -> float:
        """The pitch moved to the nearest end of the gimbal's range (unchanged inside it)."""
        low, high = self.gimbal_pitch_deg
        return float(min(max(pitch_deg, low), high))

    def speed_problem(self, speed_m_s: float) -> str | None:
        if self.max_speed_m_s is None or speed_m_s <= self.max_speed_m_s:
            return None
        return (f"{speed_m_s:g} m/s is above the {self.label}'s waypoint speed limit of "
                f"{self.max_speed_m_s:g} m/s")


LITCHI = AircraftLimits(
    "DJI Mobile SDK (Litchi)", (-90.0, 0.0), max_speed_m_s=15.0, max_waypoints=99,
    min_spacing_m=0.5, max_spacing_m=2000.0,
    source="DJI Mobile SDK: DJIWaypoint (gimbal pitch -90..0), DJIWaypointMission (2 to 99 "
           "waypoints, adjacent ones 0.5 to 2000 m apart, autoFlightSpeed up to 15 m/s)")
"""Litchi's limits: DJI's Mobile SDK waypoint missions (see the module docstring)."""

MAVLINK = AircraftLimits(
    "generic MAVLink gimbal", (-90.0, 20.0),
    source="ArduPilot's default mount limits MNT1_PITCH_MIN -90, MNT1_PITCH_MAX 20; PX4 "
           "documents no default")
"""A generic gimbal for the MAVLink formats (see the module docstring)."""

MAP = AircraftLimits("map", (-90.0, 90.0), source="maps are not flown")
"""Map formats: no limit."""


def check_mission_limits(mission: Mission, limits: AircraftLimits) -> None:
    """Refuse a :class:`~nbvplan.io.missions.common.Mission` the aircraft cannot fly.

    Checks, in order: each view's gimbal pitch, the cruise speed, the number of waypoints, and
    the 3D distance between consecutive waypoints.

    Raises
    ------
    InputError
        One line naming the view (field: its name), or ``cruise_speed_m_s``, ``waypoints``.
    """
    for waypoint in mission.views:
        problem = limits.pitch_problem(waypoint.pitch_deg)
        if problem is not None:
            raise InputError("", waypoint.name, problem)
    problem = limits.speed_problem(mission.flight.cruise_speed_m_s)
    if problem is not None:
        raise InputError("", "cruise_speed_m_s", problem)
    count = len(mission.waypoints)
    if limits.max_waypoints is not None and count > limits.max_waypoints:
        raise InputError("", "waypoints", f"the {limits.label} takes at most "
                         f"{limits.max_waypoints} waypoints per mission; this one has {count} "
                         f"({len(mission.views)} views and the 2 climb points): fly fewer views "
                         "in each (`max_flight_time_s`, or `drones` for more sorties)")
    points = np.array([w.position_w for w in mission.waypoints])
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    for k, step in enumerate(steps):
        names = f"{mission.waypoints[k].name} and {mission.waypoints[k + 1].name}"
        if limits.min_spacing_m is not None and step < limits.min_spacing_m:
            raise InputError("", mission.waypoints[k + 1].name, f"{names} are {step:.2f} m "
                             f"apart; the {limits.label} needs at least "
                             f"{limits.min_spacing_m:g} m between consecutive waypoints")
        if limits.max_spacing_m is not None and step > limits.max_spacing_m:
            raise InputError("", mission.waypoints[k + 1].name, f"{names} are {step:.0f} m "
                             f"apart; the {limits.label} takes at most "
                             f"{limits.max_spacing_m:g} m between consecutive waypoints")
