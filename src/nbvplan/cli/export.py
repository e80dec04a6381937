"""``nbvplan export``: a plan as a flyable mission (QGroundControl, MAVLink, DJI, Litchi, maps).

What is flown and where the take-off point comes from is :mod:`nbvplan.runs.export`'s to say;
this command parses the options, prints the safety findings, the take-off point, the notes for
the pilot and the route summary.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from nbvplan.cli.app import app
from nbvplan.cli.common import (
    FRAME_OPTION_NAMES,
    MESH_HELP,
    RUN_FIELDS,
    CrsOption,
    OffsetOption,
    console,
    handles_input_errors,
    naming_options,
    option_errors,
    out_console,
    parse_frame,
    parse_numbers,
)
from nbvplan.flight import FlightConfig, SafetyConfig
from nbvplan.runs.export import SORTIE_MODE_TEXT, ExportOptions, run_export

EXPORT_DEFAULTS = ExportOptions()
FLIGHT_DEFAULTS = FlightConfig()
SAFETY_DEFAULTS = SafetyConfig()
EXPORT_OPTION_NAMES = {"cruise_speed_m_s": "--speed", "max_flight_time_s": "--battery-s",
                       "drone_model": "--drone-model",
                       "clearance_m": "--min-distance", "min_agl_m": "--min-agl",
                       "fmt": "--format", "home_m": "--home", "homes_m": "--home",
                       **FRAME_OPTION_NAMES}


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
        "--origin", help="LAT,LON,ALT of the local ENU frame's origin (degrees, degrees, "
        "metres); used when the plan records no frame.")] = None,
    crs: CrsOption = None,
    offset: OffsetOption = None,
    mesh: Annotated[Path | None, typer.Option(
        "--mesh", help=f"{MESH_HELP} With it, every waypoint and leg is checked for "
        "clearance and height, and fixed or dropped.")] = None,
    home: Annotated[list[str] | None, typer.Option(
        "--home", help="X,Y,Z take-off point in the local frame, metres; every height counts "
        "from it. On the mesh with --mesh (X,Y alone takes Z from it). Default: the ground "
        "below the first initial camera (from --mesh, or from a DJI photo's height above "
        "take-off). With --sorties simultaneous give it once per drone.")] = None,
    autopilot: Annotated[str, typer.Option(
        "--autopilot", help="px4 or ardupilot (qgc and wpl: gimbal and heading commands, "
        "firmware).")] = EXPORT_DEFAULTS.autopilot,
    photo_command: Annotated[str, typer.Option(
        "--photo-command", help="qgc and wpl: image-start-capture (MAV_CMD_IMAGE_START_CAPTURE: "
        "PX4, ArduPilot 4.4 or later) or digicam-control (MAV_CMD_DO_DIGICAM_CONTROL: "
        "ArduPilot before 4.4).")] = EXPORT_DEFAULTS.photo_command,
    drone_model: Annotated[str, typer.Option(
        "--drone-model", help="m3e (Mavic 3 Enterprise), m30, m300 or m350 (wpml).")
    ] = EXPORT_DEFAULTS.drone_model,
    drones: Annotated[int, typer.Option(
        "--drones", help="Sorties to split the views over (drones, or batteries), each from "
        "home and back within --battery-s less the reserve, the longest as short as it can be "
        "(OR-Tools); above 1, --out is a folder: one mission per sortie and sorties.json.")
    ] = EXPORT_DEFAULTS.drones,
    sorties: Annotated[str, typer.Option(
        "--sorties", help="sequential (default: one after another, one drone with several "
        "batteries or one drone at a time) or simultaneous (launched together, each from its "
        "own --home, kept --separation apart over their timed paths; a sortie that comes too "
        "near is raised in layers within its band, else refused).")
    ] = EXPORT_DEFAULTS.sorties,
    separation: Annotated[float, typer.Option(
        "--separation", help="Simultaneous sorties: smallest distance between two drones at "
        "every instant, metres (default 10: each may be some 3 m off its path and 1 m "
        "across).")] = EXPORT_DEFAULTS.separation_m,
    reserve: Annotated[float, typer.Option(
        "--reserve", help="Share of --battery-s kept in reserve at landing, 0 to 0.9.")
    ] = EXPORT_DEFAULTS.reserve,
    clearance: Annotated[float, typer.Option(
        "--min-distance", "--clearance", help="Smallest exact distance from every waypoint and "
        "leg to any face of the mesh, metres (plan's --floor-clearance is a height instead).")
    ] = SAFETY_DEFAULTS.clearance_m,
    unknown_clearance: Annotated[float | None, typer.Option(
        "--unknown-clearance", help="Let waypoints and legs stand over ground the mesh does "
        "not cover, at least this many metres above the highest surface within 15 m of the "
        "mesh's nearest covered cell (default: a view there is dropped, a leg across it drops "
        "its lower-value end).", show_default=False)] = SAFETY_DEFAULTS.unknown_clearance_m,
    min_agl: Annotated[float, typer.Option(
        "--min-agl", help="Smallest height above the surface beneath, metres.")
    ] = SAFETY_DEFAULTS.min_agl_m,
    speed: Annotated[float, typer.Option("--speed", help="Cruise speed, m/s.")
                     ] = FLIGHT_DEFAULTS.cruise_speed_m_s,
    battery_s: Annotated[float | None, typer.Option(
        "--battery-s", help="Longest flight, seconds: the lowest-value views are dropped "
        "until the route fits.")] = None,
    altitude: Annotated[str, typer.Option(
        "--altitude", help="relative (above take-off) or amsl (above mean sea level: qgc, wpl, "
        "kml, geojson).")] = EXPORT_DEFAULTS.altitude,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the route search's random "
                                                     "restarts.")] = 0,
    gimbal_pitch_range: Annotated[str | None, typer.Option(
        "--gimbal-pitch-range", help="MIN,MAX gimbal pitch the aircraft takes, degrees (0 "
        "horizon, -90 nadir). Default: the format's aircraft: wpml the --drone-model's "
        "(Mavic 3 Enterprise -90,35; M30 and H20 -120,45), litchi DJI's SDK waypoints -90,0, "
        "qgc/wpl a generic gimbal -90,20 (ArduPilot's default mount limits); maps none.")
    ] = None,
    clamp_gimbal: Annotated[bool, typer.Option(
        "--clamp-gimbal", help="Clamp a view pitched outside the gimbal's range to its nearest "
        "limit (each named) instead of refusing the export.")] = False,
) -> None:
    """Order the planned views into a short, checked flight and write it as a mission.

    Example: nbvplan export plan/plan.json --format qgc --out mission.plan --mesh scene.ply
    """
    with option_errors(EXPORT_OPTION_NAMES):
        flight = FlightConfig(cruise_speed_m_s=speed, max_flight_time_s=battery_s)
        safety = SafetyConfig(clearance_m=clearance, min_agl_m=min_agl,
                              unknown_clearance_m=unknown_clearance)
        options = ExportOptions(
            fmt=fmt, autopilot=autopilot, photo_command=photo_command, drone_model=drone_model,
            drones=drones, reserve=reserve, sorties=sorties, separation_m=separation,
            altitude=altitude, home_m=_parse_home(home[0]) if home and len(home) == 1 else None,
            homes_m=tuple(_parse_home(text) for text in home) if home and len(home) > 1 else (),
            frame=parse_frame(origin, crs, offset), flight=flight, safety=safety, seed=seed,
            gimbal_pitch_range_deg=parse_numbers(gimbal_pitch_range, 2, "--gimbal-pitch-range"),
            clamp_gimbal=clamp_gimbal)

    def on_route(route) -> None:
        for finding in route.findings:
            style = "yellow" if finding.resolved else "bold red"
            text = escape(f"{finding.view}: {finding.problem} -> {finding.action}")
            console.print(f"[{style}]safety:[/] {text}", highlight=False, soft_wrap=True)

    with option_errors(EXPORT_OPTION_NAMES, RUN_FIELDS):
        run = run_export(plan, out, options, mesh, on_route)
    if run.ignored_origin:
        console.print(escape(f"note: the plan records its frame ({run.frame.describe()}); "
                             "--origin/--crs is ignored"), highlight=False, soft_wrap=True)
    if run.home_found is not None:
        point = run.home_w
        found = naming_options(run.home_found, EXPORT_OPTION_NAMES)
        console.print(escape(f"home: ({point[0]:.2f}, {point[1]:.2f}, {point[2]:.2f}) m, "
                             f"{found}; give --home to choose another take-off point"),
                      highlight=False, soft_wrap=True)
    for name, planned_deg, flown_deg in run.clamped:
        console.print(escape(f"gimbal: {name} clamped from {planned_deg:+g} to {flown_deg:+g} "
                             f"deg ({run.limits.describe_gimbal()})"),
                      highlight=False, soft_wrap=True)
    for note in run.notes:
        note = naming_options(note, EXPORT_OPTION_NAMES)
        console.print(f"[yellow]note:[/] {escape(note)}", highlight=False, soft_wrap=True)
    _print_summary(run, fmt)
    if len(run.routes) > 1:
        _print_sorties(run, options)


def _print_sorties(run, options: ExportOptions) -> None:
    """How the sorties are flown and, launched together, how near they come."""
    out_console.print(escape(f"sorties: {options.sorties} ({SORTIE_MODE_TEXT[options.sorties]})"),
                      highlight=False, soft_wrap=True)
    if run.separation is None:
        return
    for number, raised in enumerate(run.separation.raises_m, start=1):
        if raised:
            out_console.print(f"sortie {number} raised {raised:g} m (its climb point and every "
                              "view) to keep the separation", highlight=False, soft_wrap=True)
    i, j, closest = run.separation.closest
    out_console.print(
        f"closest approach {closest.distance_m:.1f} m (sorties {i + 1} and {j + 1}, "
        f"{closest.time_s:.0f} s after launch; separation {options.separation_m:g} m); the "
        f"paths themselves come {run.path_gap_m:.1f} m apart: a drone that falls behind its "
        "timeline may come that near", highlight=False, soft_wrap=True)


def _parse_home(text: str | None) -> tuple[float, ...] | None:
    """``--home`` as 3 numbers, or 2 (x, y: the height from the mesh); None when not given."""
    if text is not None and text.count(",") == 1:
        return parse_numbers(text, 2, "--home")
    return parse_numbers(text, 3, "--home")


def _print_summary(run, fmt: str) -> None:
    for number, route in enumerate(run.routes, start=1):
        name = f"sortie {number}" if len(run.routes) > 1 else "route"
        out_console.print(
            f"{name}: {len(route.order)} view{'s' if len(route.order) != 1 else ''}, "
            f"{route.length_m:.1f} m, estimated flight time "
            f"{route.flight_time_s:.0f} s ({route.flight_time_s / 60:.1f} min)",
            highlight=False, soft_wrap=True)
        for dropped in route.dropped:
            out_console.print(escape(f"dropped {dropped.name}: {dropped.reason}"),
                              highlight=False, soft_wrap=True)
    flown = sum(route.length_m for route in run.routes)
    if len(run.routes) == 1:
        saved = 1.0 - flown / run.plan_order_length_m if run.plan_order_length_m else 0.0
        how = f"{100 * saved:.1f} % shorter"
    else:
        how = f"in {len(run.routes)} sorties, the longest " \
              f"{max(r.flight_time_s for r in run.routes):.0f} s"
    out_console.print(f"the planned order in one flight: {run.plan_order_length_m:.1f} m; "
                      f"flown: {flown:.1f} m ({how})", highlight=False, soft_wrap=True)
    for name in run.dropped_by_split:
        out_console.print(escape(f"dropped {name}: no sortie can hold it within the battery"),
                          highlight=False, soft_wrap=True)
    out_console.print(escape(f"wrote {', '.join(str(p) for p in run.written)} ({fmt})"),
                      highlight=False, soft_wrap=True)
