"""What every ``nbvplan`` command shares: consoles, the input-error wrapper, option parsing,
the options several commands take, and the mapping of configuration fields to option names.

Commands live in the modules of :mod:`nbvplan.cli`, each adding its commands to the one app by
decorator. Every option is declared the same way, ``Annotated[type, typer.Option(...)] =
default``, with the default taken from the options dataclass of the run it feeds. A bad value
becomes one line naming the file (or option) and the field, and exit code 2.
"""

from __future__ import annotations

import contextlib
import functools
import inspect
import math
import warnings
from collections.abc import Callable, Mapping
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from nbvplan.checks import check_integer
from nbvplan.errors import InputError
from nbvplan.fitness import FITNESS_KINDS
from nbvplan.planner import ROI_KINDS
from nbvplan.runs.inputs import CANOPY_KINDS, SceneModel

console = Console(stderr=True)
out_console = Console()


# The choices are the core's: one list of fitness kinds and of regions of interest.
Fitness = StrEnum("Fitness", {kind: kind for kind in FITNESS_KINDS})
Roi = StrEnum("Roi", {kind: kind for kind in ROI_KINDS})
Canopy = StrEnum("Canopy", {kind: kind for kind in CANOPY_KINDS})


def option_name(field: str, renames: Mapping[str, str] | None = None) -> str:
    """The command-line option that sets a configuration field: ``renames`` where given, else
    ``--`` and the field without its unit suffix, hyphenated (``z_range_m`` -> ``--z-range``,
    ``n_threads`` -> ``--threads``)."""
    if renames and field in renames:
        return renames[field]
    name = field.removeprefix("n_")
    for unit in ("_m", "_deg", "_s"):
        name = name.removesuffix(unit)
    return "--" + name.replace("_", "-")


@contextlib.contextmanager
def option_errors(renames: Mapping[str, str] | None = None):
    """Inside, an InputError about a configuration field (no file named) is raised again
    against the option that sets it, so the one line names what the user typed."""
    try:
        yield
    except InputError as error:
        if error.source:
            raise
        raise InputError(option_name(error.field, renames), "", error.message) from None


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


def camera_source(path: Path, camera_model: str | None = None, origin: str | None = None):
    """A :class:`~nbvplan.runs.inputs.CameraSource` from the command line's text options."""
    from nbvplan.runs.inputs import CameraSource

    return CameraSource(path, parse_camera_model(camera_model), parse_origin(origin))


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


def check_seed(seed: int) -> None:
    """``--seed`` is an integer >= 0."""
    with option_errors():
        check_integer("seed", seed, 0)


class LazyProgress:
    """Progress bars that appear with their first task, so that bad input found before any
    work starts is printed as its one line alone. A context manager, like rich's Progress."""

    def __init__(self):
        self._progress: Progress | None = None

    def __enter__(self) -> LazyProgress:
        return self

    def __exit__(self, *exc) -> None:
        if self._progress is not None:
            self._progress.stop()

    def add_task(self, description: str, **fields):
        if self._progress is None:
            self._progress = progress_bars()
            self._progress.start()
        fields.setdefault("info", "")
        return self._progress.add_task(description, **fields)

    def update(self, task, **fields) -> None:
        self._progress.update(task, **fields)

    def reset(self, task, **fields) -> None:
        self._progress.reset(task, **fields)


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


MESH_HELP = "Scene mesh (PLY, OBJ, STL or GLB), metres, the same frame as the cameras."
CAMERAS_HELP = ("The cameras already placed: our camera file (JSON, see README) or pose CSV, a "
                "folder of DJI photos, a COLMAP model, an OpenDroneMap/OpenSfM project, a "
                "Metashape .xml or a NeRF transforms.json (told from the path).")

MeshArgument = Annotated[Path, typer.Argument(help=MESH_HELP)]
CamerasOption = Annotated[Path, typer.Option("--cameras", help=CAMERAS_HELP)]
OutFolderOption = Annotated[Path, typer.Option("--out", help="Output folder (created if "
                                                              "needed).")]
ExactOption = Annotated[bool, typer.Option(
    "--exact", help="Score every candidate with exact ray queries to every vertex (the "
    "reference path; 10x slower or more). By default candidates are scored on a sample of "
    "16384 vertices from a per-scene depth table (the distance each vertex sees along each "
    "direction, for cameras anywhere) and the best few re-scored exactly.")]
OriginOption = Annotated[str | None, typer.Option(
    "--origin", help="LAT,LON,ALT (degrees, degrees, metres) of the mesh frame's origin, "
    "for geotagged photos; default: the camera file's origin, else the first photo.")]
ResumeOption = Annotated[bool, typer.Option(
    "--resume", help="Go on with an interrupted run of the same command, inputs and "
    "options in the same --out (its checkpoint.json), instead of starting over.")]
CameraModelOption = Annotated[str | None, typer.Option(
    "--camera-model", help="WIDTH_PX,HEIGHT_PX,HFOV_DEG of the camera, for pose CSVs "
    "(name,x,y,z,pitch_deg,yaw_deg; they have none), photos without a focal length and NeRF "
    "frames without intrinsics.")]
GroundOption = Annotated[str, typer.Option(
    "--ground", help="The ground under the mesh, which the fitness of --roi ground sums over "
    "while the mesh occludes: none (the mesh's own), auto (estimated from the mesh: lowest "
    "surface seen through gaps, interpolated under the crowns), or a DTM GeoTIFF (in the mesh "
    "frame; beside an OpenDroneMap mesh in its UTM zone) or a ground mesh.")]
CanopyOption = Annotated[Canopy, typer.Option(
    "--canopy", help="mesh: the canopy as the mesh has it; slab: a 2.5D photogrammetry "
    "canopy read as a slab over open space between the trunks (walls of gaps dropped; needs "
    "--ground).")]


def scene_model(ground: str, canopy: Canopy) -> SceneModel:
    """The scene model of --ground and --canopy."""
    with option_errors():
        return SceneModel(ground=ground, canopy=canopy.value)


ThreadsOption = Annotated[int | None, typer.Option("--threads", help="Threads (default: all "
                                                                      "cores).")]
