"""Command-line interface: ``bayesval <command>``; each command lives in the module of its name, the
options they share in :mod:`.options`, the one error printer in :mod:`.errors`."""

from bayesval.cli import (  # noqa: F401  (register)
    calibrate,
    campaign,
    compare,
    demo,
    export_fmu,
    fit,
    manoeuvres,
    metrics,
    run,
    sensitivity,
    simulate,
    test,
)
from bayesval.cli._app import app

__all__ = ["app"]
