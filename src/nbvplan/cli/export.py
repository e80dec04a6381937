"""``nbvplan export``: a plan as a flyable mission (QGroundControl, MAVLink, DJI, Litchi, maps).

The command orders the planned views into a short route (:mod:`nbvplan.flight`), checks it
against the mesh when one is given, prints every safety finding and the route summary, and
writes the mission atomically (:mod:`nbvplan.io.missions`). All input is checked before the
route is computed; bad input is one line and exit code 2.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.markup import escape

from nbvplan.cli.app import app
from nbvplan.cli.common import (
    MESH_HELP,
    check_seed,
    console,
    handles_input_errors,
    out_console,
    parse_numbers,
    parse_origin,
)
from nbvplan.errors import InputError


@app.command()
@handles_input_errors
def export(
    plan: Annotated[Path, typer.Argument(help="Plan camera file (plan.json from nbvplan plan); "
                                              "its planned cameras are flown.")],
    fmt: Annotated[str, typer.Option("--format", help="qgc (QGroundControl .plan), wpl (QGC "
                                     "WPL 110 text), wpml (DJI KMZ), litchi (CSV), kml or "
                                     "geojson (maps, with footprints).")],
    out: Annotated[Path, typer.Option("--out", help="Output file.")],
    origin: Annotated[str | None, typer.Option(
        "--origin", help="LAT,LON,ALT of the local frame's origin (degrees, degrees, metres); "
        "used when the plan has no origin.")] = None,
    mesh: Annotated[Path | None, typer.Option(
        "--mesh", help=f"{MESH_HELP} With it, every waypoint and leg is checked for "
        "clearance and height, and fixed or dropped.")] = None,
    home: Annotated[str | None, typer.Option(
        "--home", help="X,Y,Z take-off point in the local frame, metres (default 0,0,0).")] = None,
    autopilot: Annotated[str, typer.Option(
        "--autopilot", help="px4 or ardupilot (qgc and wpl: gimbal command, firmware).")] = "px4",
    drone: Annotated[str, typer.Option(
        "--drone", help="m3e (Mavic 3 Enterprise), m30, m300 or m350 (wpml).")] = "m3e",
    clearance: Annotated[float, typer.Option(
        "--clearance", help="Smallest distance to the mesh, metres.")] = 3.0,
    min_agl: Annotated[float, typer.Option(
        "--min-agl", help="Smallest height above the surface beneath, metres.")] = 5.0,
    speed: Annotated[float, typer.Option("--speed", help="Cruise speed, m/s.")] = 5.0,
    battery_s: Annotated[float | None, typer.Option(
        "--battery-s", help="Longest flight, seconds: the lowest-value views are dropped "
        "until the route fits.")] = None,
    altitude: Annotated[str, typer.Option(
        "--altitude", help="relative (above take-off) or amsl (above mean sea level: qgc, wpl, "
        "kml, geojson).")] = "relative",
    seed: Annotated[int, typer.Option("--seed", help="Seed of the route search's random "
                                                     "restarts.")] = 0,
) -> None:
    """Order the planned views into a short, checked flight and write it as a mission.

    Example: nbvplan export plan/plan.json --format qgc --out mission.plan --mesh scene.ply
    """
    from nbvplan.flight import plan_route
    from nbvplan.io.atomic import ensure_writable_dir
    from nbvplan.io.cameras import read_camera_file
    from nbvplan.io.missions import (
        ALTITUDE_MODES,
        ALTITUDES_BY_FORMAT,
        AUTOPILOTS,
        DRONES,
        FORMATS,
        build_mission,
        write_mission,
    )

    check_seed(seed)
    _check_choice(fmt, FORMATS, "--format")
    _check_choice(autopilot, AUTOPILOTS, "--autopilot")
    _check_choice(drone, tuple(DRONES), "--drone")
    _check_choice(altitude, ALTITUDE_MODES, "--altitude")
    if altitude not in ALTITUDES_BY_FORMAT[fmt]:
        raise InputError("--altitude", "", f"{fmt} missions take relative altitudes only")
    given_origin = parse_origin(origin)
    home_w = np.array(parse_numbers(home, 3, "--home") or (0.0, 0.0, 0.0))
    flight, safety = _configs(speed, battery_s, clearance, min_agl)
    if out.is_dir():
        raise InputError(str(out), "--out", "is a folder; give a file name")
    ensure_writable_dir(out.parent)

    camera_file = read_camera_file(plan)
    planned = sorted((r for r in camera_file.cameras if r.role == "planned"),
                     key=lambda r: r.step)
    if not planned:
        raise InputError(str(plan), "cameras", 'has no planned camera (role "planned")')
    geo = camera_file.origin or given_origin
    if geo is None:
        raise InputError(str(plan), "origin", "missing; the plan has no origin: give "
                         "--origin LAT,LON,ALT")
    if camera_file.origin is not None and given_origin not in (None, camera_file.origin):
        console.print("note: the plan has an origin; --origin is ignored")
    scene = None
    if mesh is not None:
        from nbvplan.io.mesh import load_scene

        scene = load_scene(mesh)

    route = plan_route([r.camera.name for r in planned],
                       [r.camera.position_m for r in planned], _view_values(planned),
                       np.random.default_rng(seed), home_w, flight, scene, safety)
    for finding in route.findings:
        style = "yellow" if finding.resolved else "bold red"
        text = escape(f"{finding.view}: {finding.problem} -> {finding.action}")
        console.print(f"[{style}]safety:[/] {text}", highlight=False, soft_wrap=True)
    if route.unresolved:
        raise InputError("--home", "", "the flight is not safe (see above); nothing written")
    if not route.order:
        raise InputError(str(plan), "cameras", "no view is left to fly (every one dropped)")
    mission = build_mission([r.camera for r in planned], [r.step for r in planned], route,
                            geo, altitude, scene, name=f"nbvplan {plan.stem}")
    write_mission(out, mission, fmt, autopilot, drone)
    if autopilot == "ardupilot" and fmt in ("qgc", "wpl"):
        # ArduCopter yaws by its WP_YAW_BEHAVIOR parameter, not by a waypoint's heading field.
        console.print("[yellow]note:[/] ArduCopter does not fly a waypoint's heading field; "
                      "the photos' headings follow its WP_YAW_BEHAVIOR setting, not the plan",
                      highlight=False, soft_wrap=True)
    _print_summary(route, out, fmt)


def _check_choice(value: str, choices: tuple[str, ...], option: str) -> None:
    if value not in choices:
        raise InputError(option, "", f"must be one of {', '.join(choices)}; got {value!r}")


def _configs(speed, battery_s, clearance, min_agl):
    """FlightConfig and SafetyConfig, with their errors naming the option."""
    from nbvplan.flight import FlightConfig, SafetyConfig

    options = {"cruise_speed_m_s": "--speed", "max_flight_time_s": "--battery-s",
               "clearance_m": "--clearance", "min_agl_m": "--min-agl"}
    try:
        return (FlightConfig(cruise_speed_m_s=speed, max_flight_time_s=battery_s),
                SafetyConfig(clearance_m=clearance, min_agl_m=min_agl))
    except InputError as error:
        raise InputError(options.get(error.field, error.field), "", error.message) from None


def _view_values(planned) -> np.ndarray:
    """What each view is worth: its newly seen vertex count where every view has one, else its
    fitness (a count is comparable across views; fitness is what the planner maximised)."""
    counts = [r.extra.get("n_newly_seen") for r in planned]
    if all(isinstance(c, int | float) and not isinstance(c, bool) for c in counts):
        return np.array(counts, dtype=np.float64)
    return np.array([r.fitness for r in planned], dtype=np.float64)


def _print_summary(route, out: Path, fmt: str) -> None:
    n_views = len(route.order)
    out_console.print(
        f"route: {n_views} views; planned order {route.planned_length_m:.1f} m, route "
        f"{route.length_m:.1f} m (saved {100 * route.saved_fraction:.1f} %); "
        f"estimated flight time {route.flight_time_s:.0f} s "
        f"({route.flight_time_s / 60:.1f} min); {len(route.dropped)} dropped",
        highlight=False, soft_wrap=True)
    for dropped in route.dropped:
        out_console.print(escape(f"dropped {dropped.name}: {dropped.reason}"), highlight=False,
                          soft_wrap=True)
    out_console.print(escape(f"wrote {out} ({fmt})"), highlight=False, soft_wrap=True)
