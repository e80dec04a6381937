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
import re
import warnings
from collections.abc import Callable, Collection, Mapping
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from nbvplan.cli.fields import CAMERA_HELP, SEGMENTS_HELP
from nbvplan.errors import InputError
from nbvplan.fitness import FITNESS_KINDS, PRIOR_DISCOUNTS
from nbvplan.roi import ROI_KINDS
from nbvplan.runs.inputs import CANOPY_KINDS, SceneModel

console = Console(stderr=True)
out_console = Console()


# The choices are the core's: one list of fitness kinds and of regions of interest.
Fitness = StrEnum("Fitness", {kind: kind for kind in FITNESS_KINDS})
Roi = StrEnum("Roi", {kind: kind for kind in ROI_KINDS})
PriorDiscountKind = StrEnum("PriorDiscountKind", {kind: kind for kind in PRIOR_DISCOUNTS})
Canopy = StrEnum("Canopy", {kind: kind for kind in CANOPY_KINDS})


def option_name(field: str, renames: Mapping[str, str] | None = None) -> str:
    """The command-line option that sets a configuration field: ``renames`` where given, else
    ``--`` and the field without its unit suffix, hyphenated (``z_range_m`` -> ``--z-range``,
    ``n_threads`` -> ``--threads``)."""
    if renames and field in renames:
        return renames[field]
    name = field.removeprefix("n_")
    for unit in ("_m", "_cm", "_deg", "_s"):
        name = name.removesuffix(unit)
    return "--" + name.replace("_", "-")


RUN_FIELDS = frozenset({"out", "resume", "segments", "cell_m", "ground", "search_area", "area_m",
                        "prior", "home_m", "max_flight_time_s", "separation_m", "altitude",
                        "fmt"})
"""The fields of the runs' options and arguments that their errors name (a run never names an
option): :func:`option_errors` reports them as the options that set them."""
FILE_FIELDS = frozenset({"out", "resume", "segments", "cell_m", "search_area"})
"""Of those, the ones an error that names a file names too: which option the file (or folder)
came from, or which option's value did not suit it."""


FIELD_MENTION = re.compile(r"`([a-z][a-z0-9_]*)`")
"""How a run's message names a field the user may set (``give `mesh`, or X,Y,Z``): the field
in backquotes, which :func:`naming_options` turns into the option that sets it."""


def naming_options(text: str, renames: Mapping[str, str] | None = None) -> str:
    """A run's text (an error's message, a note) with every field it names in backquotes
    named as the option that sets it (:func:`option_name`): ``give `home_m` X,Y,Z`` ->
    ``give --home X,Y,Z``."""
    return FIELD_MENTION.sub(lambda match: option_name(match[1], renames), text)


@contextlib.contextmanager
def option_errors(renames: Mapping[str, str] | None = None,
                  fields: Collection[str] | None = None, also: Collection[str] = ()):
    """Inside, an InputError about a configuration field is raised again against the option
    that sets it, so the one line names what the user typed: one that names no file becomes
    the option's (only for ``fields``, where given: around a run, whose core may name fields
    no option sets); one that names a file keeps it, its field (of :data:`FILE_FIELDS` or
    ``also``, alone or before a space: ``search_area features[0]``) named as the option. The
    fields its message names (:data:`FIELD_MENTION`) become options too, whichever it is."""
    try:
        yield
    except InputError as error:
        message = naming_options(error.message, renames)
        head, _, rest = error.field.partition(" ")
        if not error.source and (fields is None or head in fields):
            raise InputError(option_name(error.field, renames), "", message) from None
        if error.source and (head in FILE_FIELDS or head in also):
            raise InputError(error.source, f"{option_name(head, renames)} {rest}".strip(),
                             message) from None
        if message != error.message:
            raise InputError(error.source, error.field, message) from None
        raise


def handles_input_errors(command: Callable) -> Callable:
    """Turn our input errors into one line and exit 2, and Ctrl-C into a clean stop."""

    resumable = "resume" in inspect.signature(command).parameters

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except InputError as error:
            # A field the message names outside option_errors gets its option's plain name.
            line = str(InputError(error.source, error.field, naming_options(error.message)))
            console.print(f"[bold red]error:[/] {escape(line)}", highlight=False,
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


def gsd_limit_m(max_gsd_cm: float | None) -> float | None:
    """``--max-gsd`` (centimetres per pixel, as photogrammetry states it) in the core's metres:
    the one conversion of it; None (off) stays None. Its range is the core's
    (:func:`~nbvplan.planner_config.check_max_gsd_m`), its error stated in centimetres."""
    from nbvplan.planner_config import MAX_GSD_M, check_max_gsd_m

    if max_gsd_cm is None:
        return None
    try:
        return check_max_gsd_m(max_gsd_cm / 100.0)
    except InputError:
        raise InputError("--max-gsd", "", f"must be a number of centimetres in (0, "
                         f"{100.0 * MAX_GSD_M:g}], got {max_gsd_cm:g}") from None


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


def camera_source(path: Path | list[Path], camera_model: str | None = None,
                  origin: str | None = None, crs: str | None = None, offset: str | None = None,
                  camera: str | None = None):
    """A :class:`~nbvplan.runs.inputs.CameraSource` from the command line's text options
    (the mesh frame from ``--origin``, or ``--crs`` and ``--offset``); ``path`` may be the
    list of a repeated ``--cameras``."""
    from nbvplan.runs.inputs import CameraSource

    paths = list(path) if isinstance(path, list | tuple) else [path]
    return CameraSource(paths[0], parse_camera_model(camera_model, camera),
                        frame=parse_frame(origin, crs, offset), more_paths=tuple(paths[1:]))


FRAME_OPTION_NAMES = {"offset_m": "--offset", "crs": "--crs", "origin": "--origin"}


def parse_frame(origin: str | None = None, crs: str | None = None, offset: str | None = None):
    """The mesh frame of ``--origin`` or ``--crs`` [``--offset``], checked; None for none."""
    from nbvplan.runs.inputs import FrameOptions

    geo_origin = parse_origin(origin)
    offsets = None
    if offset is not None:
        count = offset.count(",") + 1
        offsets = parse_numbers(offset, 3 if count == 3 else 2, "--offset")
    with option_errors(FRAME_OPTION_NAMES):
        return FrameOptions(crs=crs, offset_m=offsets, origin=geo_origin).frame()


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


def search_area_options(text: str | None):
    """The :class:`~nbvplan.runs.inputs.SearchAreaOptions` of ``--search-area``: a path with a
    GeoJSON or KML suffix is a file, anything else must be the four numbers of a box."""
    from nbvplan.io.gis import SEGMENT_SUFFIXES
    from nbvplan.runs.inputs import SearchAreaOptions

    if text is not None and Path(text).suffix.lower() in SEGMENT_SUFFIXES:
        return SearchAreaOptions(path=Path(text))
    try:
        box = parse_numbers(text, 4, "--search-area")
    except InputError as error:
        raise InputError(error.source, "", f"{error.message}: give X0,Y0,X1,Y1 (metres, the "
                         "mesh frame) or a .geojson or .kml file") from None
    with option_errors():
        return SearchAreaOptions(box_m=box)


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


def parse_camera_model(text: str | None, camera: str | None = None):
    """``"W,H,HFOV"`` -> Intrinsics for sources without any (pose CSVs, photos without a focal
    length), else the ``--camera`` preset's; None when neither is given."""
    from nbvplan.camera import Intrinsics
    from nbvplan.camera_presets import camera_preset

    values = parse_numbers(text, 3, "--camera-model")
    if values is None:
        if camera is None:
            return None
        with option_errors():
            return camera_preset(camera).intrinsics()
    width, height, hfov = values
    if width != int(width) or height != int(height):
        raise InputError("--camera-model", "", "width and height must be whole pixels")
    try:
        return Intrinsics.from_hfov(int(width), int(height), hfov)
    except InputError as error:
        raise InputError("--camera-model", error.field, error.message) from None


MESH_HELP = "Scene mesh (PLY, OBJ, STL or GLB), metres, the same frame as the cameras."
CAMERAS_HELP = ("The cameras already placed: our camera file (JSON, see docs/formats.md) or "
                "pose CSV, a folder of DJI photos, a COLMAP model, an OpenDroneMap/OpenSfM "
                "project, a Metashape .xml or a NeRF transforms.json (told from the path).")

MeshArgument = Annotated[Path, typer.Argument(help=MESH_HELP)]
CamerasOption = Annotated[Path, typer.Option("--cameras", help=CAMERAS_HELP)]
PlacedCamerasOption = Annotated[list[Path], typer.Option(
    "--cameras", help=CAMERAS_HELP + " Give it more than once to add sources, e.g. the plan "
    "and a folder of the photos its flight took: all count as placed, in the first's frame.")]
OutFolderOption = Annotated[Path, typer.Option("--out", help="Output folder (created if "
                                                              "needed).")]
OriginOption = Annotated[str | None, typer.Option(
    "--origin", help="LAT,LON,ALT (degrees, degrees, metres): the mesh frame is local ENU "
    "about this point (geotagged photos go there; GIS layers need a frame). Default: the "
    "mesh's georeference (OpenDroneMap), the camera file's frame, else the first photo.")]
ResumeOption = Annotated[bool, typer.Option(
    "--resume", help="Go on with an interrupted run of the same command, inputs and "
    "options in the same --out (its checkpoint.json), instead of starting over.")]
CameraModelOption = Annotated[str | None, typer.Option(
    "--camera-model", help="WIDTH_PX,HEIGHT_PX,HFOV_DEG of the camera, for pose CSVs "
    "(name,x,y,z,pitch_deg,yaw_deg; they have none), photos without a focal length and NeRF "
    "frames without intrinsics.")]


def scene_model(ground: str, canopy: Canopy) -> SceneModel:
    """The scene model of --ground and --canopy."""
    with option_errors():
        return SceneModel(ground=ground, canopy=canopy.value)


def prior_options(prior: str | None, rings: str | None,
                  discount: PriorDiscountKind | str = PRIOR_DISCOUNTS[0]):
    """The lost-person prior of --prior, --prior-rings and --prior-discount."""
    from nbvplan.runs.prior import PriorOptions

    with option_errors():
        return PriorOptions(prior=prior, prior_rings_m=parse_numbers(rings, 4, "--prior-rings"),
                            discount=str(discount))


PresetOption = Annotated[str | None, typer.Option("--camera", help=CAMERA_HELP)]
CrsOption = Annotated[str | None, typer.Option(
    "--crs", help="The mesh frame's projected CRS when the mesh is in one (EPSG:32632, "
    "EPSG:32632+5773, a PROJ string or WKT; metres), shifted by --offset. Default: an "
    "OpenDroneMap mesh's odm_georeferencing/coords.txt, a .prj beside the mesh, else the "
    "cameras' own frame. Not with --origin.")]
OffsetOption = Annotated[str | None, typer.Option(
    "--offset", help="X,Y[,Z] metres the mesh is shifted from --crs (mesh = CRS - offset), as "
    "OpenDroneMap's coords.txt says.")]
SegmentsOption = Annotated[Path | None, typer.Option("--segments", help=SEGMENTS_HELP)]
SearchAreaOption = Annotated[str | None, typer.Option(
    "--search-area", metavar="X0,Y0,X1,Y1|AREA.geojson|AREA.kml", help="Where the person is "
    "searched for, apart from the mesh (which may reach beyond it): a box in the mesh frame, "
    "metres, or the polygons of a GeoJSON or KML file (CalTopo/SARTopo segments, joined; "
    "WGS84, so it needs the mesh frame's geography, as --segments does). The fitness counts "
    "only the vertices inside it (with --roi ground, the ground inside it), the default pose "
    "box is its bounding box grown by --margin (--area still sets the box), and the coverage "
    "shares, layers and segment table count only there. Default: the whole mesh.",
    show_default=False)]
