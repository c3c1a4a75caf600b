"""Command-line interface: ``bayesval <command>``; each command lives in the module of its name, the
options they share in :mod:`.options`, the one error printer in :mod:`.errors`."""

from bayesval.cli import calibrate, campaign, compare, demo, fit, metrics, run, simulate, test  # noqa: F401  (register)
from bayesval.cli._app import app

__all__ = ["app"]
