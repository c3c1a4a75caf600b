"""`bayesval campaign` command (to be filled)."""

from bayesval.cli._app import app  # noqa: F401
