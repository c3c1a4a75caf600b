"""Command-line interface: ``bayesval <command>``; each command lives in its own module."""

from bayesval.cli import campaign, fit, run, simulate, study, test  # noqa: F401  (register commands)
from bayesval.cli._app import app

__all__ = ["app"]
