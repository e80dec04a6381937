"""The one typer application; every command module adds its commands to it by decorator."""

from __future__ import annotations

import typer

app = typer.Typer(
    help="Plan next-best views for a drone camera that must see the ground under a forest canopy.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
