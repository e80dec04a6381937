"""What every ``nbvplan`` command shares: consoles, the input-error wrapper, option parsing.

Commands live in :mod:`nbvplan.cli` and in the ``cli_*`` modules it registers; each of them
checks its input with these helpers, so every bad value becomes one line naming the file (or
option) and the field, and exit code 2.
"""

from __future__ import annotations

import contextlib
import functools
import inspect
import math
import warnings
from collections.abc import Callable
from enum import StrEnum

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from nbvplan.errors import InputError

console = Console(stderr=True)
out_console = Console()


class Fitness(StrEnum):
    visibility = "visibility"
    geometry = "geometry"


class Roi(StrEnum):
    all = "all"
    ground = "ground"


def handles_input_errors(command: Callable) -> Callable:
    """Turn our input errors into one line and exit 2, and Ctrl-C into a clean stop."""

    resumable = "resume" in inspect.signature(command).parameters

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except InputError as error:
            console.print(f"[bold red]error:[/] {escape(str(error))}", highlight=False,
                          soft_wrap=True)
            raise typer.Exit(2) from None
        except KeyboardInterrupt:
            if resumable:
                console.print("[yellow]interrupted:[/] the finished steps are saved; run the "
                              "same command with --resume to go on")
            else:
                console.print("[yellow]interrupted:[/] nothing was written for the unfinished "
                              "step")
            raise typer.Exit(130) from None

    return wrapper


def parse_numbers(text: str | None, count: int, option: str) -> tuple[float, ...] | None:
    """``"a,b,c"`` -> floats, checked for count and finiteness; None stays None."""
    if text is None:
        return None
    parts = [p.strip() for p in text.split(",")]
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise InputError(option, "", f"expected {count} comma-separated numbers, "
                         f"got {text!r}") from None
    if len(values) != count:
        raise InputError(option, "", f"expected {count} comma-separated numbers, "
                         f"got {len(values)}")
    if not all(math.isfinite(v) for v in values):
        raise InputError(option, "", f"numbers must be finite, got {text!r}")
    return values


@contextlib.contextmanager
def warnings_as_lines():
    """Print each warning raised inside (a photo left out, a roll dropped) as one line on
    stderr, never as a Python warning; also when the block fails, since they say why."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            yield caught
        finally:
            for warning in caught:
                console.print(f"[yellow]warning:[/] {escape(str(warning.message))}",
                              highlight=False, soft_wrap=True)


def read_camera_source(path, camera_model: str | None = None, role: str = "initial",
                       origin=None, photo_frame=None):
    """Cameras from any source nbvplan reads (our JSON/CSV, a photo folder, COLMAP, OpenSfM,
    Metashape, NeRF; told from the path), the readers' warnings printed as lines.

    ``origin`` (a GeoOrigin) or ``photo_frame`` (the mesh's geo-reference): the frame
    geotagged photos are put in (see :func:`nbvplan.io.camera_sources.read_cameras`)."""
    from nbvplan.io.camera_sources import read_cameras

    intrinsics = parse_camera_model(camera_model)
    with warnings_as_lines():
        return read_cameras(path, intrinsics=intrinsics, role=role, origin=origin,
                            photo_frame=photo_frame)


def parse_origin(text: str | None):
    """``"lat,lon,alt"`` -> GeoOrigin, checked; None stays None."""
    from nbvplan.io.cameras import GeoOrigin

    values = parse_numbers(text, 3, "--origin")
    if values is None:
        return None
    try:
        return GeoOrigin(*values)
    except InputError as error:
        raise InputError("--origin", error.field, error.message) from None


def check_positive(value: int, option: str, minimum: int = 1) -> None:
    if value < minimum:
        raise InputError(option, "", f"must be >= {minimum}, got {value}")


def progress_bars() -> Progress:
    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TextColumn("{task.fields[info]}"), TimeElapsedColumn(), console=console)


def summary_table(plan, title: str) -> Table:
    table = Table(title=title)
    for column in ("step", "name", "x (m)", "y (m)", "z (m)", "pitch", "yaw", "fitness",
                   "seen", "new"):
        table.add_column(column, justify="right")
    for view in plan.views:
        c = view.camera
        table.add_row(str(view.step), c.name, *(f"{v:.1f}" for v in c.position_m),
                      f"{c.pitch_deg:.1f}", f"{c.yaw_deg:.1f}", f"{view.fitness:.4g}",
                      str(view.n_seen), str(view.n_newly_seen))
    return table


def parse_camera_model(text: str | None):
    """``"W,H,HFOV"`` -> Intrinsics for pose CSVs (which carry no intrinsics); None stays None."""
    from nbvplan.camera import Intrinsics

    values = parse_numbers(text, 3, "--camera-model")
    if values is None:
        return None
    width, height, hfov = values
    if width != int(width) or height != int(height):
        raise InputError("--camera-model", "", "width and height must be whole pixels")
    try:
        return Intrinsics.from_hfov(int(width), int(height), hfov)
    except InputError as error:
        raise InputError("--camera-model", error.field, error.message) from None


def check_seed(seed: int) -> None:
    if seed < 0:
        raise InputError("--seed", "", f"must be >= 0, got {seed}")


EXACT_OPTION = typer.Option(
    False, "--exact", help="Score every candidate with exact ray queries to every vertex (the "
    "reference path; about 10x slower). By default candidates are scored on a sample of "
    "16384 vertices (from a per-scene sky table when above the mesh) and the best few "
    "re-scored exactly.")
ORIGIN_OPTION = typer.Option(
    None, "--origin", help="LAT,LON,ALT (degrees, degrees, metres) of the mesh frame's origin, "
    "for geotagged photos; default: the camera file's origin, else the first photo.")
RESUME_OPTION = typer.Option(
    False, "--resume", help="Go on with an interrupted run of the same command, inputs and "
    "options in the same --out (its checkpoint.json), instead of starting over.")
CAMERA_MODEL_OPTION = typer.Option(
    None, "--camera-model", help="WIDTH_PX,HEIGHT_PX,HFOV_DEG of the camera, needed when "
    "--cameras is a pose CSV (name,x,y,z,pitch_deg,yaw_deg).")
MESH_HELP = "Scene mesh (PLY, OBJ, STL or GLB), metres, the same frame as the cameras."
CAMERAS_HELP = ("The cameras already placed: our camera file (JSON, see README) or pose CSV, a "
                "folder of DJI photos, a COLMAP model, an OpenDroneMap/OpenSfM project, a "
                "Metashape .xml or a NeRF transforms.json (told from the path).")
