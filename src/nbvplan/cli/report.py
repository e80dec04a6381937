"""``nbvplan report``: one self-contained HTML page for the output folder of a command.

What the page shows and where it comes from is :mod:`nbvplan.runs.report`'s to say; this
command parses the options, draws the progress bars and prints what was written.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from nbvplan.cli.app import app
from nbvplan.cli.common import (
    LazyProgress,
    handles_input_errors,
    option_errors,
    out_console,
    parse_numbers,
)
from nbvplan.report.html import DEFAULT_MAX_FACES

REPORT_OPTION_NAMES = {"home_m": "--home"}


@app.command()
@handles_input_errors
def report(
    folder: Annotated[Path, typer.Argument(
        help="Output folder of nbvplan plan, select, simulate or demo.")],
    out: Annotated[Path, typer.Option("--out", help="The HTML file to write.")],
    mesh: Annotated[Path | None, typer.Option(
        "--mesh", help="Scene mesh the cameras belong to (PLY, OBJ, STL or GLB). Needed for "
        "plan and select folders; for a study it replaces the regenerated forest.")] = None,
    max_faces: Annotated[int, typer.Option(
        "--max-faces", help="Most triangles in the 3D view; larger meshes are simplified by "
        "vertex clustering.")] = DEFAULT_MAX_FACES,
    home: Annotated[str | None, typer.Option(
        "--home", help="X,Y,Z (or X,Y on the mesh) take-off point of the route in the local "
        "frame, metres (default: the ground below the first initial camera, as nbvplan "
        "export finds it with --mesh).")] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the route search's random "
                                                     "restarts (as nbvplan export).")] = 0,
) -> None:
    """Write one HTML page (no network needed) with the 3D scene, cameras, route and figures.

    Example: nbvplan report plan/ --mesh forest/scene.ply --out report.html
    """
    from nbvplan.runs.report import run_report

    home_m = parse_numbers(home, 2 if home and home.count(",") == 1 else 3, "--home")
    with LazyProgress() as progress, option_errors(REPORT_OPTION_NAMES, also=("mesh",)):
        def on_task(name: str, total: int):
            task = progress.add_task(name, total=total)
            return lambda n: progress.update(task, advance=n)

        written = run_report(folder, out, mesh, max_faces, home_m, seed, on_task)
    out_console.print(f"wrote {written.out} ({written.size_bytes / 1024:.0f} kB): "
                      f"{written.n_initial} initial cameras, {written.n_views} planned views, "
                      f"{written.n_faces:,} faces", highlight=False, soft_wrap=True)
