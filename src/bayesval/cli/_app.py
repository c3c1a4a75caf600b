"""The Typer application object, the decorator that registers a command, and the stdout console."""

from __future__ import annotations

from collections.abc import Callable

import typer
from rich.console import Console

from bayesval.cli.errors import user_errors

app = typer.Typer(no_args_is_help=True, add_completion=False,
                  help="Bayesian validation of an abstract vehicle model against a reference.")


def command(name: str) -> Callable[[Callable], Callable]:
    """Register ``bayesval <name>``, its user errors printed by :func:`bayesval.cli.errors.user_errors`."""

    def register(func: Callable) -> Callable:
        app.command(name)(user_errors(func))
        return func

    return register


def stdout_console(min_width: int = 120) -> Console:
    """The console for a command's results; on a file or pipe at least ``min_width`` wide, so tables
    with full metric names are not cut."""
    console = Console()
    if not console.is_terminal:
        console.width = max(console.width, min_width)
    return console
