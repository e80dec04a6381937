"""The ``nbvplan`` command line: parses, calls the runs and the core, prints.

One typer app (:mod:`.app`); each module adds its commands to it by decorator: :mod:`.plan`
(plan, select, coverage), :mod:`.sim` (forest, render, simulate, demo), :mod:`.export`,
:mod:`.report` and :mod:`.cameras` (the ``cameras`` group). Every command checks all of its
input before it computes anything and writes its outputs atomically, so bad input or Ctrl-C
never leaves a half-written file. Bad input is one line on stderr naming the file (or option)
and the field, and exit code 2.
"""

from __future__ import annotations

import sys

# Importing a command module adds its commands to the app, in this order in --help.
# isort: off
from nbvplan.cli import plan, sim, export, report, cameras  # noqa: F401
# isort: on
from nbvplan.cli.app import app
from nbvplan.cli.common import console
from nbvplan.errors import InputError


def main() -> None:
    """Console-script entry point."""
    try:
        app()
    except InputError as error:  # raised outside a command (never expected; belt and braces)
        console.print(f"[bold red]error:[/] {error}", highlight=False)
        sys.exit(2)


__all__ = ["app", "main"]
