"""``nbvplan cameras ...``: camera files from drone photos and photogrammetry projects.

The readers' warnings (a photo left out, a roll dropped, lens distortion ignored) are printed
as one line each on stderr, never as Python warnings; bad input is one line and exit 2.
"""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from nbvplan.cli.app import app
from nbvplan.cli.common import (
    CameraModelOption,
    CrsOption,
    OffsetOption,
    PresetOption,
    handles_input_errors,
    out_console,
    parse_camera_model,
    parse_frame,
    warnings_as_lines,
)
from nbvplan.errors import InputError


class Role(StrEnum):
    initial = "initial"
    candidate = "candidate"


SourceArgument = Annotated[Path, typer.Argument(
    help="Where the cameras are: a folder of DJI photos, a COLMAP model folder (or its "
    "project with sparse/0), an OpenDroneMap project or reconstruction.json, transforms.json "
    "(NeRF), a Metashape camera .xml, or our own .json/.csv. The format is told from the path.")]
CameraFileOption = Annotated[Path, typer.Option(
    "--out", help="Camera file to write (.json keeps everything; .csv keeps poses only).")]
SourceOriginOption = Annotated[str | None, typer.Option(
    "--origin", help="LAT,LON,ALT (degrees, degrees, metres): put geotagged cameras in local "
    "ENU about this point. Default: the source's own geo-reference (ODM: its mesh frame; "
    "OpenSfM: reference_lla), else the first photo. Not with --crs.")]
RoleOption = Annotated[Role, typer.Option(
    "--role", help="initial = photos already taken (seen by the planner); candidate = poses "
    "for select/brute force.")]


cameras_app = typer.Typer(help="Camera files from drone photos and photogrammetry projects.",
                          no_args_is_help=True)
app.add_typer(cameras_app, name="cameras")


@cameras_app.command("convert")
@handles_input_errors
def convert(
    source: SourceArgument,
    out: CameraFileOption,
    origin: SourceOriginOption = None,
    crs: CrsOption = None,
    offset: OffsetOption = None,
    role: RoleOption = Role.initial,
    camera: PresetOption = None,
    camera_model: CameraModelOption = None,
) -> None:
    """Convert cameras from photos or a photogrammetry project into our camera file.

    Example: nbvplan cameras convert flight1/ --out cameras.json
    """
    from nbvplan.io.camera_conversion import SkippedCameraWarning
    from nbvplan.io.camera_sources import detect_camera_format, read_cameras
    from nbvplan.io.cameras import write_camera_file

    frame = parse_frame(origin, crs, offset)
    intrinsics = parse_camera_model(camera_model, camera)
    if out.suffix.lower() not in (".json", ".csv"):
        raise InputError(str(out), "--out", "must end in .json or .csv")
    kind = detect_camera_format(source)

    with warnings_as_lines() as caught:
        camera_file = read_cameras(source, intrinsics=intrinsics, role=role.value,
                                   frame=frame)
    skipped = sum(w.message.count for w in caught if isinstance(w.message, SkippedCameraWarning))
    write_camera_file(out, camera_file)
    where = ""
    if camera_file.origin is not None:
        o = camera_file.origin
        where = f"; origin {o.lat_deg:.7f}, {o.lon_deg:.7f}, {o.alt_m:.2f} m"
    elif camera_file.frame is not None:
        where = f"; frame {camera_file.frame.describe()}"
    out_console.print(escape(f"{kind}: {len(camera_file.cameras)} cameras, {skipped} skipped; "
                             f"wrote {out}{where}"), highlight=False, soft_wrap=True)


@cameras_app.command("presets")
@handles_input_errors
def presets() -> None:
    """List the drone camera presets --camera takes (image size, fields of view, source)."""
    from rich.table import Table

    from nbvplan.camera_presets import PRESETS

    table = Table(title="camera presets (DJI's published specifications)")
    for column in ("name", "camera", "image (px)", "diagonal FOV", "horizontal FOV"):
        table.add_column(column)
    for preset in PRESETS.values():
        table.add_row(preset.name, preset.description,
                      f"{preset.width_px} x {preset.height_px}",
                      f"{preset.diagonal_fov_deg:g} deg", f"{preset.horizontal_fov_deg:.1f} deg")
    out_console.print(table)
