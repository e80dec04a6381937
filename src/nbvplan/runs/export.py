"""The ``export`` run: a plan as a flyable mission (QGroundControl, MAVLink, DJI, Litchi, maps).

The run orders the planned views into a short route (:mod:`nbvplan.flight`), checks it
against the mesh when one is given, tells its listener the safety findings, and writes the
mission atomically (:mod:`nbvplan.io.missions`). All input is checked before the route is
computed.

The take-off point (home). Every height of a mission counts from it, so it must be where the
drone really takes off (:func:`takeoff_point`): ``--home X,Y,Z`` (on the mesh when ``--mesh`` is
given; ``--home X,Y`` takes Z from the mesh), else with ``--mesh`` the ground below the first
initial camera, else the ground below the first initial camera that knows its height above
take-off (a DJI photo's RelativeAltitude); a home taken so is returned with how it was
found. Without any of these the export is refused: the local frame's z = 0 is not the ground
(for cameras read from DJI photos it is the first photo's height in the air; in an
OpenDroneMap grid it is height 0 of the grid). A waypoint below take-off height is refused as
well.

The mesh frame (where the plan's metres lie on the Earth): the one the plan records (its
``origin`` or ``frame``, written by ``plan`` and ``select``), else the one the options give
(``--crs``/``--offset`` or ``--origin``), else the mesh's own georeference with ``--mesh`` (an
OpenDroneMap project's ``coords.txt``, a ``.prj`` beside it). Every position, heading and
footprint goes through it (:class:`~nbvplan.io.frames.MeshFrame`, PROJ).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nbvplan.checks import check_choice, check_integer, check_number
from nbvplan.errors import InputError
from nbvplan.flight import (
    FlightConfig,
    Route,
    SafetyConfig,
    path_length_m,
    plan_route,
    surface_heights_m,
)
from nbvplan.flight.sorties import (
    DEFAULT_SEPARATION_M,
    SORTIE_MODES,
    Separation,
    TimedPath,
    closest_path_approach,
    split_sorties,
    stack_sorties,
    timed_path,
)
from nbvplan.io.atomic import ensure_writable_dir, write_bytes_atomic, write_text_atomic
from nbvplan.io.cameras import CameraRecord, GeoOrigin, read_camera_file
from nbvplan.io.frames import MeshFrame, as_frame, mesh_georeference
from nbvplan.io.mesh import load_scene
from nbvplan.io.missions import (
    ALTITUDE_MODES,
    ALTITUDES_BY_FORMAT,
    AUTOPILOTS,
    DRONES,
    FORMATS,
    PHOTO_COMMANDS,
    SUFFIXES,
    AircraftLimits,
    Mission,
    build_mission,
    check_mission_limits,
    default_limits,
    render_mission,
)
from nbvplan.scene import Scene


@dataclass(frozen=True)
class ExportOptions:
    """What ``export`` writes and how the drone flies; the defaults are the command line's."""

    fmt: str = "qgc"
    """One of :data:`~nbvplan.io.missions.FORMATS`."""
    autopilot: str = "px4"
    """One of :data:`~nbvplan.io.missions.AUTOPILOTS` (qgc and wpl)."""
    photo_command: str = "image-start-capture"
    """One of :data:`~nbvplan.io.missions.PHOTO_COMMANDS` (qgc and wpl)."""
    drone_model: str = "m3e"
    """One of :data:`~nbvplan.io.missions.DRONES` (wpml)."""
    drones: int = 1
    """Sorties the views are split over (drones, or batteries of one drone), each within the
    battery budget; with more than one the output is a folder of one mission per sortie."""
    sorties: str = "sequential"
    """How several sorties are flown, one of :data:`~nbvplan.flight.sorties.SORTIE_MODES`:
    ``sequential`` (one after another: one drone with several batteries, or one drone at a
    time), or ``simultaneous`` (launched together, each from its own take-off point in
    ``homes_m``, kept ``separation_m`` apart over their timed paths)."""
    separation_m: float = DEFAULT_SEPARATION_M
    """Smallest distance between simultaneous sorties at every instant, metres; in (0, 1000]."""
    homes_m: tuple[tuple[float, ...], ...] = ()
    """Simultaneous sorties: one take-off point per drone, each as ``home_m`` (x, y, z, or x, y
    on the mesh); () with one drone or sequential sorties (``home_m`` is their one home)."""
    altitude: str = "relative"
    """One of :data:`~nbvplan.io.missions.ALTITUDE_MODES`."""
    home_m: tuple[float, ...] | None = None
    """Take-off point (x, y, z), or (x, y) on the mesh; None: found as :func:`takeoff_point`
    says."""
    origin: GeoOrigin | None = None
    """Shorthand for ``frame``: local ENU about this point."""
    frame: MeshFrame | None = None
    """The mesh frame, for a plan that records none."""
    flight: FlightConfig = field(default_factory=FlightConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    reserve: float = 0.0
    """Share of the battery budget kept in reserve: each sortie flies within
    ``max_flight_time_s * (1 - reserve)``; in [0, 0.9]."""
    seed: int = 0
    """Seed of the route search's random restarts."""
    gimbal_pitch_range_deg: tuple[float, float] | None = None
    """(lowest, highest) gimbal pitch the aircraft takes, degrees; None: the format's default
    aircraft (:func:`~nbvplan.io.missions.default_limits`)."""
    clamp_gimbal: bool = False
    """Clamp a view pitched outside the gimbal's range to its nearest limit (and say so),
    instead of refusing the export."""

    def __post_init__(self) -> None:
        check_choice("format", self.fmt, FORMATS)
        object.__setattr__(self, "reserve", check_number("reserve", self.reserve, 0.0, 0.9))
        check_choice("autopilot", self.autopilot, AUTOPILOTS)
        check_choice("photo_command", self.photo_command, PHOTO_COMMANDS)
        check_choice("drone_model", self.drone_model, tuple(DRONES))
        check_integer("drones", self.drones, 1, 100)
        check_choice("sorties", self.sorties, SORTIE_MODES)
        object.__setattr__(self, "separation_m", check_number(
            "separation_m", self.separation_m, 0.0, 1000.0, low_open=True))
        homes = tuple(tuple(float(v) for v in home) for home in self.homes_m)
        object.__setattr__(self, "homes_m", homes)
        if homes and self.home_m is not None:
            raise InputError("", "home_m", "give one home, or one per drone, not both")
        if len(homes) > 1 and (self.sorties != "simultaneous" or len(homes) != self.drones):
            raise InputError("", "home_m", f"{len(homes)} take-off points: several are for "
                             f"simultaneous sorties, one per drone (`sorties` simultaneous, "
                             f"`drones` {len(homes)})")
        if self.sorties == "simultaneous" and self.drones > 1 and len(homes) != self.drones:
            raise InputError("", "home_m", f"simultaneous sorties are launched together, so "
                             f"each of the {self.drones} drones needs its own take-off point: "
                             f"give `homes_m`: a take-off point once per drone ({self.drones} "
                             "times), or fly them one after another (`sorties` sequential)")
        check_choice("altitude", self.altitude, ALTITUDE_MODES)
        check_integer("seed", self.seed, 0)
        frame = as_frame(self.origin, self.frame)
        object.__setattr__(self, "frame", frame)
        object.__setattr__(self, "origin", frame.origin if frame is not None else None)
        if self.altitude not in ALTITUDES_BY_FORMAT[self.fmt]:
            raise InputError("", "altitude", f"{self.fmt} missions take relative altitudes only")
        self.limits()  # a bad --gimbal-pitch-range is refused before anything is read
        problem = self.limits().speed_problem(self.flight.cruise_speed_m_s)
        if problem is not None:
            raise InputError("", "cruise_speed_m_s", f"{problem}: fly slower")

    def limits(self) -> AircraftLimits:
        """What the aircraft accepts: the format's default, with ``gimbal_pitch_range_deg``."""
        limits = default_limits(self.fmt, self.drone_model)
        if self.gimbal_pitch_range_deg is None:
            return limits
        return limits.with_pitch_range(self.gimbal_pitch_range_deg)


@dataclass(frozen=True, eq=False)
class ExportRun:
    """What an export computed and wrote."""

    route: Route
    mission: Mission
    home_w: np.ndarray
    """(3,) float64, metres: the take-off point."""
    home_found: str | None
    """How the take-off point was found, when it was not given in full (a field it names in
    backquotes, as an InputError's message does)."""
    notes: tuple[str, ...]
    """What the pilot must know or set for this format and firmware."""
    ignored_origin: bool
    """A frame (or origin) was given, but the plan records its own."""
    out: Path
    frame: MeshFrame | None = None
    """The mesh frame the mission was converted through."""
    routes: tuple[Route, ...] = ()
    """Every sortie's checked flight (``route`` is the first)."""
    dropped_by_split: tuple[str, ...] = ()
    """Views no sortie could hold within the battery, lowest value first."""
    written: tuple[Path, ...] = ()
    """The files written."""
    plan_order_length_m: float = 0.0
    """Length of one flight through every view in the plan's order, for comparison."""
    clamped: tuple[tuple[str, float, float], ...] = ()
    """(view, planned pitch, pitch flown) of each view clamped to the gimbal's range."""
    limits: AircraftLimits | None = None
    """What the aircraft accepts, as checked."""
    separation: Separation | None = None
    """Simultaneous sorties: how far each was raised, and how near each pair comes."""
    path_gap_m: float | None = None
    """Simultaneous sorties: how near their paths come in space, whatever the time."""


def run_export(plan: Path, out: Path, options: ExportOptions, mesh: Path | None = None,
               on_route: Callable[[Route], None] | None = None) -> ExportRun:
    """Fly the planned cameras of ``plan`` as a mission in ``out``; ``on_route(route)`` is
    called once the route is checked, before an unsafe one is refused."""
    if options.home_m is not None and len(options.home_m) == 2 and mesh is None:
        raise InputError("", "home_m", "X,Y alone takes Z from the mesh: give `mesh`, or X,Y,Z")
    if options.drones == 1:
        if out.is_dir():
            raise InputError(str(out), "out", "is a folder; give a file name")
        ensure_writable_dir(out.parent)
    else:
        if out.exists() and not out.is_dir():
            raise InputError(str(out), "out", "with `drones` above 1 the missions go into a "
                             "folder: give a folder")
        # The folder itself is made only once every mission is ready.
        ensure_writable_dir(out if out.is_dir() else _existing_parent(out))
    camera_file = read_camera_file(plan)
    planned = sorted((r for r in camera_file.cameras if r.role == "planned"),
                     key=lambda r: r.step)
    if not planned:
        raise InputError(str(plan), "cameras", 'has no planned camera (role "planned")')
    limits = options.limits()
    planned, clamped = _within_gimbal_range(planned, limits, options.clamp_gimbal, plan)
    frame = camera_file.frame or options.frame
    if frame is None and mesh is not None:
        frame = mesh_georeference(mesh)
    if frame is None:
        raise InputError(str(plan), "origin", "missing; the plan records no mesh frame (origin "
                         "or frame): give `origin` LAT,LON,ALT (local ENU) or `crs` EPSG:XXXX "
                         "[`offset_m` X,Y]")
    ignored_origin = camera_file.frame is not None and options.frame not in (
        None, camera_file.frame)
    scene = load_scene(mesh) if mesh is not None else None
    homes = [takeoff_point(home, scene, camera_file.cameras)
             for home in (options.homes_m or (options.home_m,))]
    home_w, home_found = homes[0]
    values = view_values(planned)
    positions = np.array([r.camera.position_m for r in planned])
    ceilings = band_ceilings_w(planned)
    column_tops = band_column_tops_w(planned)

    def _route(order: list[int], home=home_w, raise_m: float = 0.0) -> Route:
        """The checked flight through ``planned[order]``, in that order first, from ``home``;
        its climb point and views ``raise_m`` higher."""
        raised = positions[order] + np.array([0.0, 0.0, raise_m])
        fly = flight if not raise_m else dataclasses.replace(
            flight, takeoff_height_m=flight.takeoff_height_m + raise_m)
        return plan_route([planned[i].camera.name for i in order], raised, values[order],
                          np.random.default_rng(options.seed), home, fly, scene,
                          options.safety, ceilings[order], column_tops[order] + raise_m)

    budget = options.flight.max_flight_time_s
    # Every sortie flies within the battery less the reserve.
    flight = options.flight if budget is None else dataclasses.replace(
        options.flight, max_flight_time_s=budget * (1.0 - options.reserve))
    together = options.sorties == "simultaneous" and options.drones > 1
    separation = None
    try:
        split = split_sorties(positions, values,
                              np.array([h for h, _ in homes]) if together else home_w,
                              options.drones, flight, rng=np.random.default_rng(options.seed))
    except InputError as error:
        if error.field == "budget_s":
            raise InputError("", "max_flight_time_s", error.message) from None
        raise
    # One sortie: the solver's order or the planned one, whichever route is shorter once
    # checked (the solver's tour is usually shorter than 2-opt/Or-opt's, benchmarks/sorties.py).
    if options.drones == 1:
        candidates = [list(range(len(planned)))]
        if split.sorties:
            candidates.append(list(split.sorties[0]) + list(split.dropped))
        # More views flown first, then the shorter flight.
        checked = sorted(((_route(order), order) for order in candidates),
                         key=lambda pair: (-len(pair[0].order), pair[0].length_m))
        routed = [(checked[0][1], checked[0][0])]
    elif together:
        try:
            routed, separation = _kept_apart(split, homes, _route, options, positions,
                                             ceilings)
        except InputError as error:
            raise InputError("", "separation_m", error.message) from None
    else:
        routed = [(list(sortie), _route(list(sortie))) for sortie in split.sorties]
    split_dropped = [] if options.drones == 1 else list(split.dropped)
    sorties = []
    for number, (order, route) in enumerate(routed, start=1):
        if on_route is not None:
            on_route(route)
        if route.unresolved:
            raise InputError("", "home_m", "the flight is not safe (see above); nothing "
                             "written")
        if route.order:
            sorties.append((number, order, route))
    if not sorties:
        raise InputError(str(plan), "cameras", "no view is left to fly (every one dropped)")
    missions = []
    for number, order, route in sorties:
        try:
            mission = build_mission([planned[i].camera for i in order],
                                    [planned[i].step for i in order], route, frame,
                                    options.altitude, scene,
                                    name=f"nbvplan {plan.stem}"
                                    + (f" sortie {number}" if options.drones > 1 else ""))
            if options.fmt == "wpml":
                mission.home_ellipsoidal_height_m()  # refused before anything is written
        except InputError as error:
            if error.field == "altitude":
                raise InputError("", "altitude", error.message) from None
            if error.field in ("crs", "position"):
                raise InputError(str(plan), "frame", error.message) from None
            if error.field != "route":
                raise
            raise InputError("", "home_m", error.message) from None
        missions.append(mission)
    contents = []
    for mission in missions:
        try:
            check_mission_limits(mission, limits)
        except InputError as error:
            if error.field == "waypoints":
                raise InputError("", "fmt", error.message) from None
            raise InputError(str(plan), error.field, error.message) from None
        contents.append(render_mission(mission, options.fmt, options.autopilot,
                                       options.drone_model, options.photo_command, limits))
    # Every file is rendered before the first is written: a refusal leaves nothing behind.
    path_gap = None
    if separation is not None and len(separation.paths) > 1:
        path_gap = min(closest_path_approach(a, b).distance_m
                       for k, a in enumerate(separation.paths) for b in separation.paths[k + 1:])
    summary = (None if options.drones == 1 else sorties_summary(
        options, missions, sorties, planned, split_dropped, budget, separation, path_gap))
    written = _write_missions(out, options, contents, sorties, summary)
    notes = flight_notes(missions[0], options.fmt, options.autopilot, options.photo_command)
    if together:
        # Each sortie counts its heights from its own take-off point.
        notes = [f"sortie {number} launches at its home ({mission.home_lat_deg:.7f}, "
                 f"{mission.home_lon_deg:.7f}); heights count from there"
                 for (number, _, _), mission in zip(sorties, missions, strict=True)] + notes[1:]
    climb = home_w + np.array([0.0, 0.0, flight.takeoff_height_m])
    plan_order_m = path_length_m(np.vstack([home_w, climb, positions, climb, home_w]))
    return ExportRun(sorties[0][2], missions[0], home_w, home_found, tuple(notes),
                     ignored_origin, out, frame, tuple(s[2] for s in sorties),
                     tuple(planned[i].camera.name for i in split_dropped), written,
                     plan_order_m, clamped=tuple(clamped), limits=limits,
                     separation=separation, path_gap_m=path_gap)


def band_ceilings_w(planned: Sequence[CameraRecord]) -> np.ndarray:
    """(N,) float64, metres, mesh frame: the top of the altitude band each view was planned in,
    as plan.json records it (``band.high_z_m``), +inf where it records none."""
    return _band_heights_w(planned, "high_z_m", np.inf)


def band_column_tops_w(planned: Sequence[CameraRecord]) -> np.ndarray:
    """(N,) float64, metres, mesh frame: for each view planned down a canopy gap's column, the
    floor it climbs to (``band.climb_to_z_m``), NaN for the others."""
    return _band_heights_w(planned, "climb_to_z_m", np.nan)


def _band_heights_w(planned: Sequence[CameraRecord], key: str, missing: float) -> np.ndarray:
    """One height of each view's ``band`` record in plan.json, ``missing`` where it has none."""
    heights = []
    for record in planned:
        band = record.extra.get("band")
        # Extra values come back from the camera file as read-only mappings, not dicts.
        value = band.get(key) if isinstance(band, Mapping) else None
        valid = (isinstance(value, int | float) and not isinstance(value, bool)
                 and np.isfinite(value))
        heights.append(float(value) if valid else missing)
    return np.array(heights, dtype=np.float64)


def _kept_apart(split, homes, route_of, options: ExportOptions, positions: np.ndarray,
                ceilings: np.ndarray) -> tuple[list[tuple[list[int], Route]], Separation]:
    """Simultaneous sorties kept ``options.separation_m`` apart over their timed paths: each
    sortie flies from its own home; a pair that comes nearer gets one sortie raised in layers
    (:func:`~nbvplan.flight.sorties.stack_sorties`), each view no higher than its band's top
    (plan.json's ``band``) or, where the plan records none, than the safety checks' lift limit
    allows (``max_lift_m``, the raise and any lift together), and losing no view. Raises
    InputError (``separation_m``) naming the sorties that cannot be kept apart."""
    orders = [list(sortie) for sortie in split.sorties]
    home_of = [homes[k][0] for k in split.homes]
    max_lift = options.safety.max_lift_m
    # How far each sortie may rise: to the lowest band top over its views, else the lift limit.
    allowed = [max(0.0, float(np.min(np.minimum(ceilings[order] - positions[order, 2],
                                                  max_lift))))
               for order in orders]
    routes: dict[tuple[int, float], Route] = {}

    def path_of(k: int, raise_m: float) -> TimedPath | None:
        route = route_of(orders[k], home_of[k], raise_m)
        if raise_m > 0:
            unraised = routes[(k, 0.0)]
            banded = np.isfinite(ceilings[orders[k]])
            over = (raise_m + route.lifts_m > max_lift + 1e-9) & ~banded
            if route.unresolved or len(route.order) < len(unraised.order) or over.any():
                return None
        routes[(k, round(raise_m, 6))] = route
        views = route.positions_w[list(route.order)]
        return timed_path(route.home_w, route.climb_w, views, route.flight)

    separation = stack_sorties(path_of, len(orders), options.separation_m, allowed)
    routed = [(orders[k], routes[(k, round(raise_m, 6))])
              for k, raise_m in enumerate(separation.raises_m)]
    return routed, separation


def _within_gimbal_range(planned: list[CameraRecord], limits: AircraftLimits, clamp: bool,
                         plan: Path) -> tuple[list[CameraRecord], list[tuple[str, float, float]]]:
    """The planned views within the gimbal's pitch range: each outside it clamped to the nearest
    limit when ``clamp``, else refused (one line naming it)."""
    kept, clamped = [], []
    for record in planned:
        camera = record.camera
        problem = limits.pitch_problem(camera.pitch_deg)
        if problem is None:
            kept.append(record)
            continue
        if not clamp:
            raise InputError(str(plan), camera.name, f"{problem}: plan it within that range, "
                             "give the gimbal's own with `gimbal_pitch_range_deg` MIN,MAX, or "
                             "`clamp_gimbal`")
        pitch = limits.clamped_pitch_deg(camera.pitch_deg)
        clamped.append((camera.name, camera.pitch_deg, pitch))
        kept.append(dataclasses.replace(record, camera=camera.with_pose(
            camera.position_m, pitch, camera.yaw_deg)))
    return kept, clamped


def _write_missions(out: Path, options: ExportOptions, contents: list[bytes], sorties: list,
                    summary: dict | None) -> tuple[Path, ...]:
    """One mission file at ``out``; with several sorties one per sortie in the folder ``out``
    (``sortie_01`` and so on, in the format's usual suffix) and ``sorties.json``."""
    if options.drones == 1:
        write_bytes_atomic(out, contents[0])
        return (out,)
    ensure_writable_dir(out)
    written = []
    for (number, _, _), content in zip(sorties, contents, strict=True):
        path = out / sortie_file_name(number, options.fmt)
        write_bytes_atomic(path, content)
        written.append(path)
    write_text_atomic(out / "sorties.json", json.dumps(summary, indent=2) + "\n")
    written.append(out / "sorties.json")
    return tuple(written)


def sortie_file_name(number: int, fmt: str) -> str:
    """The mission file of sortie ``number`` (from 1) in the sorties folder."""
    return f"sortie_{number:02d}{SUFFIXES[fmt]}"


SORTIE_MODE_TEXT = {
    "sequential": "one after another: one drone with several batteries, or one drone at a time, "
                  "each taking off only once the one before has landed",
    "simultaneous": "launched together, each drone from its own take-off point, kept apart "
                    "over their timed paths",
}
"""How each sortie mode is flown, in words (sorties.json and the console)."""


def sorties_summary(options: ExportOptions, missions: list[Mission], sorties: list,
                    planned: list[CameraRecord], dropped: list[int], budget: float | None,
                    separation: Separation | None, path_gap_m: float | None) -> dict:
    """``sorties.json``: how the sorties are flown, per sortie its file, take-off point, views
    in order, length, flight time and battery share, and for simultaneous sorties the
    separation kept: each pair's closest approach on the common timeline, how far each sortie
    was raised, and how near the paths come whatever the time."""
    entries = []
    for (number, _, route), mission in zip(sorties, missions, strict=True):
        entry = {
            "sortie": number, "file": sortie_file_name(number, options.fmt),
            "home_m": [round(float(v), 3) for v in route.home_w],
            "home_lat_lon_deg": [round(mission.home_lat_deg, 8), round(mission.home_lon_deg, 8)],
            "views": [route.names[i] for i in route.order],
            "dropped": [{"view": d.name, "reason": d.reason} for d in route.dropped],
            "length_m": round(route.length_m, 2), "flight_time_s": round(route.flight_time_s, 1),
            "battery_share": (None if budget is None
                              else round(route.flight_time_s / budget, 4))}
        if separation is not None:
            entry["raised_m"] = separation.raises_m[number - 1]
        entries.append(entry)
    summary = {"drones": options.drones, "sorties_mode": options.sorties,
               "flown": SORTIE_MODE_TEXT[options.sorties],
               "battery_s": budget, "reserve": options.reserve, "sorties": entries,
               "dropped": [planned[i].camera.name for i in dropped],
               "longest_flight_time_s": max(e["flight_time_s"] for e in entries)}
    if separation is not None:
        pairs = [{"sorties": [i + 1, j + 1], "closest_m": round(a.distance_m, 2),
                  "at_s": round(a.time_s, 1), "near_m": [round(v, 2) for v in a.point_w]}
                 for i, j, a in separation.approaches]
        summary["separation"] = {
            "minimum_m": options.separation_m,
            "closest_m": min((p["closest_m"] for p in pairs), default=None),
            "pairs": pairs,
            "paths_closest_m": None if path_gap_m is None else round(path_gap_m, 2),
            "timeline": "each drone launched at t = 0 and flying the legs, holds and climbs in "
                        "the times the flight time counts; paths_closest_m is how near the paths "
                        "come whatever the time (a drone held up by wind or a pause)"}
    return summary


def _existing_parent(path: Path) -> Path:
    """The nearest folder above ``path`` that exists (where ``path`` would be created)."""
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    return parent


def takeoff_point(home: tuple[float, ...] | None, scene: Scene | None,
                  records: Sequence[CameraRecord]) -> tuple[np.ndarray, str | None]:
    """The take-off point, (3,) float64 metres in the local frame (see the module docstring).

    ``home``: ``--home`` parsed (3 numbers, or x, y with a scene) or None; ``records``: the
    plan's camera records. Returns the point and, for a home taken from the mesh or a camera,
    how it was found (None for a home given in full); whether a given home lies on the mesh
    is :func:`nbvplan.flight.plan_route`'s check.

    Raises
    ------
    InputError
        ``home_m``: no take-off point can be told.
    """
    if home is not None and len(home) == 3:
        return np.array(home, dtype=np.float64), None
    if home is not None:
        surfaces = surface_heights_m(scene, home)
        if not len(surfaces):
            raise InputError("", "home_m", f"({home[0]:g}, {home[1]:g}) is outside the mesh: "
                             "give a take-off point on it")
        point = np.array([home[0], home[1], _mm(surfaces[-1])])
        return point, (f"the mesh's lowest surface at `home_m` {home[0]:g},{home[1]:g}")
    initial = [r for r in records if r.role == "initial"]
    if scene is not None:
        if not initial:
            raise InputError("", "home_m", "missing, and the plan has no initial camera to take "
                             "off below: give `home_m` X,Y,Z (or X,Y) on the mesh")
        camera = initial[0].camera
        surfaces = surface_heights_m(scene, camera.position_m[:2])
        if not len(surfaces):
            raise InputError("", "home_m", f"missing, and the first initial camera "
                             f"{camera.name} is outside the mesh: give `home_m` X,Y,Z on the "
                             "mesh")
        point = np.array([*camera.position_m[:2], _mm(surfaces[-1])])
        return point, (f"the mesh's lowest surface below the first initial camera "
                         f"{camera.name}")
    for record in initial:
        above = record.extra.get("relative_altitude_m")
        if isinstance(above, int | float) and not isinstance(above, bool) \
                and np.isfinite(above):
            camera = record.camera
            point = np.array([*camera.position_m[:2], camera.position_m[2] - float(above)])
            return point, (f"below the first initial camera with a height above take-off, "
                           f"{camera.name} ({float(above):g} m above it)")
    raise InputError("", "home_m", "missing: every height of the mission counts from the "
                     "take-off point, and the local frame's z = 0 need not be the ground; give "
                     "`home_m` X,Y,Z, or `mesh` to take off from the ground below the first "
                     "initial camera")


def _mm(height_m: float) -> float:
    """A mesh height to millimetres, without a negative zero: the ray engine's float32 puts
    a surface at z = 0 a hair below it."""
    return round(float(height_m), 3) + 0.0


def flight_notes(mission, fmt: str, autopilot: str, photo_command: str) -> list[str]:
    """What the pilot must know or set for this format and firmware (see docs/missions.md);
    a field a note names is in backquotes, as in an InputError's message."""
    from nbvplan.io.missions.litchi import HEADING_NOTE

    if fmt in ("kml", "geojson"):
        return []
    notes = []
    if mission.altitude == "relative":
        # The aircraft counts heights from where it actually takes off.
        notes.append(f"heights are metres above the take-off point: launch at home "
                     f"({mission.home_lat_deg:.7f}, {mission.home_lon_deg:.7f}), else every "
                     "height shifts by the difference in ground height")
    if fmt == "litchi":
        notes.append(HEADING_NOTE)
    elif fmt in ("qgc", "wpl") and autopilot == "px4":
        notes.append("PX4 turns the gimbal for DO_GIMBAL_MANAGER_PITCHYAW only with its "
                     "MAVLink gimbal v2 input enabled (MNT_MODE_IN)")
    elif fmt in ("qgc", "wpl"):
        notes.append("ArduPilot: headings are flown by CONDITION_YAW during each leg; the "
                     "gimbal pitch by DO_MOUNT_CONTROL needs a mount set up (MNT1_TYPE)")
        if photo_command == "image-start-capture":
            notes.append("ArduPilot runs IMAGE_START_CAPTURE from 4.4 on; for older firmware "
                         "export with `photo_command` digicam-control")
    return notes


def view_values(planned) -> np.ndarray:
    """What each view is worth: its newly seen vertex count where every view has one, else its
    fitness (a count is comparable across views; fitness is what the planner maximised)."""
    counts = [r.extra.get("n_newly_seen") for r in planned]
    if all(isinstance(c, int | float) and not isinstance(c, bool) for c in counts):
        return np.array(counts, dtype=np.float64)
    return np.array([r.fitness for r in planned], dtype=np.float64)
