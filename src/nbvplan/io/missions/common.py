"""What every mission format shares: the geodetic waypoints, altitudes, headings, footprints.

A :class:`Mission` is the flight of a :class:`~nbvplan.flight.Route` in geographic terms: the climb
point above home, the views in route order, the climb point again. Positions, headings and
footprints go from the mesh frame to WGS84 in one place, :func:`geodetic_from_local`, through
the plan's :class:`~nbvplan.io.frames.MeshFrame` (local ENU about an origin, or a projected CRS
less an offset, both through PROJ); a heading is turned from the frame's +y axis to true north
at its waypoint (the meridian convergence).

Altitudes (``Mission.altitude``), from each point's height in the frame's datum
(:meth:`MeshFrame.heights_m <nbvplan.io.frames.MeshFrame.heights_m>`: in ENU the origin's
``alt_m`` plus the height along the ellipsoid's normal, in a projected frame z plus the
offset):

- ``"relative"`` (default): metres above the take-off point (home), each point's height minus
  home's.
- ``"amsl"``: each point's height: metres above mean sea level when the frame's heights are
  (an ENU origin whose altitude is, a 2D CRS whose source heights are, exactly so for a
  compound CRS with a vertical datum such as EGM96). A frame with ellipsoidal heights (a 3D
  projected CRS) is refused: turning them into heights above mean sea level needs a geoid
  model, which nbvplan does not fetch.

Every writer states the mode in the file (a frame number, a mode field, a description or a
property).

No waypoint may be below the take-off point: :func:`build_mission` refuses a mission whose
relative height anywhere is negative (a home given too high, or a frame whose z = 0 is not the
ground, would otherwise send the drone tens of metres lower than planned, into the ground).
With a mesh, :func:`nbvplan.flight.plan_route` has already kept every waypoint above the
surface beneath and home on the mesh.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from nbvplan.camera import Camera
from nbvplan.errors import InputError
from nbvplan.flight import FlightConfig, Route
from nbvplan.io.frames import GeoOrigin, MeshFrame
from nbvplan.scene import Scene

"""The KML 2.2 namespace (the map export and DJI's WPML both build on KML)."""

ALTITUDE_MODES = ("relative", "amsl")
"""How a mission gives altitudes: above the take-off point, or above mean sea level."""

ALTITUDE_DECIMALS = 3
"""Altitudes and heights are written rounded to millimetres."""

DEFAULT_FOOTPRINT_RANGE_M = 100.0
"""How far from the camera a drawn footprint reaches, metres (see :func:`view_footprint_w`).
From the 15 to 60 m a drone flies at, ground beyond 100 m is seen less than 9 to 31 degrees
below the horizon: under a canopy those lines of sight end in the trees, so the footprint of a
view that looks near or above the horizon is drawn only that far (it was 500 m)."""

TAKEOFF_NAME = "take-off climb"
"""Name of the first waypoint, the climb point above home where the flight begins."""
RETURN_NAME = "return above home"
"""Name of the last waypoint, the climb point again, from which the drone lands or returns."""
COLUMN_TOP_SUFFIX = " column top"
"""A view planned down a canopy gap is reached and left through the top of its column: the
waypoint above it is named after it with this suffix (no photo)."""


@dataclass(frozen=True, eq=False)
class MissionWaypoint:
    """One waypoint of a mission, in geographic terms."""

    name: str
    """The view's name, :data:`TAKEOFF_NAME` / :data:`RETURN_NAME`, or a view's name and
    :data:`COLUMN_TOP_SUFFIX`."""
    takes_photo: bool
    """True for a view (gimbal, then one photo); False for the climb point and column tops."""
    step: int | None
    """The planning step of a view; None for the climb point and column tops."""
    position_w: np.ndarray
    """(3,) float64, metres, mesh frame: where the drone flies (after any safety lift)."""
    lat_deg: float
    lon_deg: float
    altitude_m: float
    """Altitude in the mission's :attr:`Mission.altitude` mode."""
    heading_deg: float
    """Compass heading in [0, 360): degrees clockwise from true north at the waypoint (the
    camera's yaw against the frame's +y, turned by the meridian convergence there). The climb
    point takes the heading of the view next to it, so that the drone turns while it is still
    high."""
    pitch_deg: float
    """Gimbal pitch in degrees, 0 = horizon, -90 = nadir (the neighbouring view's for the
    climb point)."""
    footprint_lonlat: np.ndarray | None
    """(K + 1, 2) float64 closed ring (lon, lat) of the view's ground footprint, K >= 3,
    counterclockwise (:func:`view_footprint_w`: its four image corners, or the part of the
    ground within the footprint range); None for the climb point and for a view that sees no
    ground within that range (it looks above the horizon)."""
    footprint_clipped: bool = False
    """The footprint is cut at the footprint range (a corner looks near or above the
    horizon)."""


@dataclass(frozen=True, eq=False)
class Mission:
    """A checked, ordered flight ready to be written in any format."""

    name: str
    frame: MeshFrame
    """The mesh frame the route was planned in."""
    altitude: str
    """One of :data:`ALTITUDE_MODES`."""
    home_lat_deg: float
    home_lon_deg: float
    home_height_m: float
    """Height of home in the frame's datum, metres (:attr:`MeshFrame.height_kind`)."""
    home_altitude_m: float
    """Home's altitude in the mission's mode (0 when relative)."""
    waypoints: tuple[MissionWaypoint, ...]
    """The climb point, the views in flight order, the climb point."""
    flight: FlightConfig
    """Speeds and times the route was planned with."""
    home_w: np.ndarray
    """(3,) float64, metres, mesh frame: the take-off point."""
    footprint_range_m: float = DEFAULT_FOOTPRINT_RANGE_M
    """How far from the camera the footprints reach, metres (:func:`view_footprint_w`)."""

    @property
    def origin(self) -> GeoOrigin | None:
        """The ENU frame's origin (None in a projected frame)."""
        return self.frame.origin

    def home_ellipsoidal_height_m(self) -> float:
        """WGS84 ellipsoidal height of home, metres: home's height where the frame's heights
        are ellipsoidal or as given, else through PROJ's geoid model.

        Raises InputError (``crs``) where that model is not on this machine."""
        return float(self.frame.ellipsoidal_heights_m(self.home_w[None, :])[0])

    @property
    def views(self) -> list[MissionWaypoint]:
        return [waypoint for waypoint in self.waypoints if waypoint.takes_photo]

    @property
    def takeoff_altitude_m(self) -> float:
        """Altitude of the climb point in the mission's mode."""
        return self.waypoints[0].altitude_m

    @property
    def altitude_reference(self) -> str:
        """The altitude mode in words, for the files that carry a description."""
        if self.altitude == "relative":
            return "altitudes in metres above the take-off point (home)"
        return f"altitudes in metres above mean sea level ({amsl_reference(self.frame)})"


def amsl_reference(frame: MeshFrame) -> str:
    """What an ``amsl`` altitude is in ``frame``, in words (see the module docstring)."""
    if frame.origin is not None:
        return f"origin altitude {frame.origin.alt_m:g} m plus height in the local frame"
    if frame.height_kind == "orthometric":
        return f"the heights of {frame.describe()}"
    return f"the heights of {frame.describe()}, as its source gave them"


def geodetic_from_local(points_w: np.ndarray, frame: MeshFrame
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mesh-frame points to WGS84 (:meth:`MeshFrame.geodetic_from_local
    <nbvplan.io.frames.MeshFrame.geodetic_from_local>`).

    Parameters
    ----------
    points_w : (N, 3) float, metres, mesh frame
    frame : where the mesh frame lies

    Returns
    -------
    lat_deg, lon_deg, height_m : (N,) float64 each; height in the frame's datum
    """
    points = np.asarray(points_w, dtype=np.float64).reshape(-1, 3)
    return frame.geodetic_from_local(points)


def geodetic_from_enu(points_w: np.ndarray, origin: GeoOrigin
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local ENU points about ``origin`` to WGS84 (:func:`geodetic_from_local` in ENU)."""
    return geodetic_from_local(points_w, MeshFrame.enu(origin))


def compass_heading_deg(yaw_deg: float) -> float:
    """A yaw in [-360, 360] as a compass heading in [0, 360) (unchanged if already there)."""
    return float(yaw_deg) % 360.0


def signed_heading_deg(yaw_deg: float) -> float:
    """A yaw as a heading in (-180, 180], the range DJI's WPML takes."""
    heading = compass_heading_deg(yaw_deg)
    return heading - 360.0 if heading > 180.0 else heading


def camera_footprint_w(camera: Camera, scene: Scene | None = None, ground_z_m: float = 0.0,
                       max_range_m: float = DEFAULT_FOOTPRINT_RANGE_M) -> np.ndarray:
    """Where the four image corners land: the camera's ground footprint.

    Each corner ray (pixels (0, 0), (W, 0), (W, H), (0, H)) ends at its first hit on the mesh
    when a scene is given; otherwise, or where it misses the mesh, at the plane z =
    ``ground_z_m``; a ray that reaches neither within ``max_range_m`` (e.g. one at or above the
    horizon) ends at that range.

    Returns
    -------
    (4, 3) float64, metres, world frame, in image-corner order.
    """
    k = camera.intrinsics
    corners_px = np.array([[0.0, 0.0], [k.width_px, 0.0], [k.width_px, k.height_px],
                           [0.0, k.height_px]])
    directions = camera.pixel_rays_w(corners_px)
    centre = camera.center_w
    reach = np.full(4, np.inf)
    if scene is not None:
        _, reach = scene.cast_rays(np.broadcast_to(centre, directions.shape), directions)
    downward = directions[:, 2] < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        to_plane = np.where(downward, (ground_z_m - centre[2]) / directions[:, 2], np.inf)
    to_plane = np.where(to_plane >= 0, to_plane, np.inf)
    reach = np.where(np.isfinite(reach), reach, to_plane)
    reach = np.minimum(reach, max_range_m)
    return centre + reach[:, None] * directions


FOOTPRINT_ARC_POINTS = 64
"""Points of the full circle a clipped footprint's far edge follows."""


def view_footprint_w(camera: Camera, scene: Scene | None = None, ground_z_m: float = 0.0,
                     max_range_m: float = DEFAULT_FOOTPRINT_RANGE_M
                     ) -> tuple[np.ndarray | None, bool]:
    """The ground a view sees, as a polygon, and whether it was cut at ``max_range_m``.

    Where every image corner's ray reaches a surface (the mesh, else the plane z =
    ``ground_z_m``) within ``max_range_m`` metres, the footprint is those four points
    (:func:`camera_footprint_w`). Else (a corner looks near or above the horizon) it is the
    exact intersection of the view's frustum with the plane z = ``ground_z_m``, cut where the
    ground is ``max_range_m`` from the camera (a circle about the point below it); None where
    that is empty: the view sees no ground within the range.

    Returns
    -------
    ring : (K, 3) float64, metres, world frame, K >= 3, not closed; or None
    clipped : True for the cut polygon
    """
    corners = camera_footprint_w(camera, scene, ground_z_m, max_range_m)
    centre = camera.center_w
    # A corner short of the range hit the mesh or the plane; one at it reached neither.
    if (np.linalg.norm(corners - centre, axis=1) < max_range_m * (1 - 1e-9)).all():
        return corners, False
    directions = (corners - centre) / np.linalg.norm(corners - centre, axis=1)[:, None]
    height = centre[2] - ground_z_m
    if height <= 0 or height >= max_range_m:
        return None, True
    radius = math.sqrt(max_range_m ** 2 - height ** 2)
    angles = np.linspace(0.0, 2 * math.pi, FOOTPRINT_ARC_POINTS, endpoint=False)
    polygon = np.column_stack([centre[0] + radius * np.cos(angles),
                               centre[1] + radius * np.sin(angles)])
    forward = camera.pixel_rays_w(np.array([[camera.intrinsics.cx_px,
                                             camera.intrinsics.cy_px]]))[0]
    for k in range(4):
        # The frustum's side through corners k and k + 1, its normal pointing inside.
        normal = np.cross(directions[k], directions[(k + 1) % 4])
        normal = normal if normal @ forward > 0 else -normal
        # On the ground: normal . (x - cx, y - cy, ground - cz) >= 0, a half-plane in x, y.
        offset = normal[2] * (ground_z_m - centre[2]) - normal[:2] @ centre[:2]
        polygon = _clip_half_plane(polygon, normal[:2], offset)
        if len(polygon) < 3:
            return None, True
    ring = np.column_stack([polygon, np.full(len(polygon), ground_z_m)])
    return ring, True


def _clip_half_plane(polygon: np.ndarray, normal_xy: np.ndarray, offset: float) -> np.ndarray:
    """The part of a convex polygon ((K, 2), in order) where normal . p + offset >= 0
    (Sutherland-Hodgman against one edge)."""
    side = polygon @ normal_xy + offset
    kept = []
    for k in range(len(polygon)):
        a, b = polygon[k], polygon[(k + 1) % len(polygon)]
        sa, sb = side[k], side[(k + 1) % len(polygon)]
        if sa >= 0:
            kept.append(a)
        if (sa >= 0) != (sb >= 0):
            kept.append(a + (b - a) * (sa / (sa - sb)))
    return np.array(kept).reshape(-1, 2)


def build_mission(cameras: Sequence[Camera], steps: Sequence[int], route: Route,
                  frame: MeshFrame | GeoOrigin, altitude: str = "relative",
                  scene: Scene | None = None, name: str = "nbvplan mission",
                  footprint_range_m: float = DEFAULT_FOOTPRINT_RANGE_M) -> Mission:
    """The mission of a route over planned cameras.

    Parameters
    ----------
    cameras, steps : the views in the route's input (planned) order, with their steps
    route : from :func:`nbvplan.flight.plan_route` over these views; its lifted positions are
        flown, and footprints are computed from them
    frame : where the mesh frame lies (a GeoOrigin: local ENU about it)
    altitude : one of :data:`ALTITUDE_MODES`
    scene : footprints hit the mesh when given, else the plane at home's height

    Raises
    ------
    InputError
        An unknown altitude mode, ``amsl`` in a frame with ellipsoidal heights, mismatched
        lengths, a route with no view, or a waypoint below the take-off point (``route``: the
        view, its height and home's).
    """
    if altitude not in ALTITUDE_MODES:
        raise InputError("", "altitude", f"must be one of {', '.join(ALTITUDE_MODES)}; "
                         f"got {altitude!r}")
    frame = frame if isinstance(frame, MeshFrame) else MeshFrame.enu(frame)
    if altitude == "amsl" and frame.height_kind == "ellipsoidal":
        raise InputError("", "altitude", f"amsl: the heights of {frame.describe()} are "
                         "ellipsoidal, and heights above mean sea level need a geoid model "
                         "nbvplan does not fetch; export with `altitude` relative")
    if not (len(cameras) == len(steps) == len(route.names)):
        raise InputError("", "cameras", "cameras, steps and the route's views differ in number")
    if not route.order:
        raise InputError("", "route", "has no view to fly")
    order = list(route.order)
    flown = [cameras[i] for i in order]
    # (camera whose heading and pitch the waypoint holds, its name, the view's index if it
    # takes the photo), row by row with the points: a view down a column has its top before
    # and after it.
    stops = [(flown[0], TAKEOFF_NAME, None)]
    points = [route.climb_w]
    for i in order:
        view = (route.positions_w[i], (cameras[i], cameras[i].name, i))
        top = route.column_tops_w[i]
        visits = [view]
        if np.isfinite(top):  # a column top stands above its view (Route.column_tops_w)
            above = (np.array([*route.positions_w[i, :2], top]),
                     (cameras[i], cameras[i].name + COLUMN_TOP_SUFFIX, None))
            visits = [above, view, above]
        for point, stop in visits:
            points.append(point)
            stops.append(stop)
    stops.append((flown[-1], RETURN_NAME, None))
    points = np.vstack([*points, route.climb_w, route.home_w])
    lat, lon, height = geodetic_from_local(points, frame)
    # Millimetres: far below GNSS accuracy, and it spares pilots the float noise of the
    # round trip through the ellipsoid (409.99999999940957 for 410).
    height = np.round(height, ALTITUDE_DECIMALS)
    home_height = float(height[-1])
    relative = np.round(height - home_height, ALTITUDE_DECIMALS)
    altitudes = relative if altitude == "relative" else height
    yaws = [camera.yaw_deg for camera, _, _ in stops]
    headings = frame.compass_headings_deg(yaws, points[:-1])
    below = np.flatnonzero(relative < 0)
    if len(below):
        row = int(below[np.argmin(relative[below])])
        name = stops[row][1] if row < len(stops) else TAKEOFF_NAME
        raise InputError("", "route", f"{name} would fly {-relative[row]:.2f} m below the "
                         f"take-off point (z = {points[row, 2]:.2f} m, home z = "
                         f"{route.home_w[2]:.2f} m): every waypoint must be at or above "
                         "take-off height (is home the real take-off point?)")
    waypoints = []
    for row, (camera, stop_name, view_index) in enumerate(stops):
        is_view = view_index is not None
        footprint, clipped = None, False
        if is_view:
            lifted = camera.with_pose(points[row], camera.pitch_deg, camera.yaw_deg)
            ground, clipped = view_footprint_w(lifted, scene, float(route.home_w[2]),
                                               footprint_range_m)
            footprint = None if ground is None else _lonlat_ring(ground, frame)
        waypoints.append(MissionWaypoint(
            name=stop_name, takes_photo=is_view,
            step=int(steps[view_index]) if is_view else None,
            position_w=points[row].copy(), lat_deg=float(lat[row]), lon_deg=float(lon[row]),
            altitude_m=float(altitudes[row]), heading_deg=float(headings[row]),
            pitch_deg=camera.pitch_deg, footprint_lonlat=footprint,
            footprint_clipped=clipped))
    return Mission(name=name, frame=frame, altitude=altitude, home_lat_deg=float(lat[-1]),
                   home_lon_deg=float(lon[-1]), home_height_m=home_height,
                   home_altitude_m=float(altitudes[-1]), waypoints=tuple(waypoints),
                   flight=route.flight, home_w=np.array(route.home_w, dtype=np.float64),
                   footprint_range_m=float(footprint_range_m))


def _lonlat_ring(corners_w: np.ndarray, frame: MeshFrame) -> np.ndarray:
    """(K, 3) footprint points -> (K + 1, 2) closed (lon, lat) ring, counterclockwise
    (RFC 7946)."""
    x, y = corners_w[:, 0], corners_w[:, 1]
    signed_area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    ring = corners_w if signed_area >= 0 else corners_w[::-1]
    lat, lon, _ = geodetic_from_local(ring, frame)
    lonlat = np.column_stack([lon, lat])
    return np.vstack([lonlat, lonlat[:1]])
