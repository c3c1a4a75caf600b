"""Errors raised at the boundary, each naming the field, the source and the offending value."""

from __future__ import annotations


class BayesvalError(Exception):
    """Base class of every error bayesval raises on purpose."""


class ParameterError(BayesvalError, ValueError):
    """A parameter or input value is out of its admissible range.

    Parameters
    ----------
    field:
        Name of the parameter (e.g. ``"m1"``, ``"payload_fraction"``).
    value:
        The offending value.
    reason:
        What is wrong with it (e.g. ``"must be > 0"``).
    source:
        Where the value came from (a file path, ``"--set"``, ``"argument"``), if known.
    """

    def __init__(self, field: str, value: object, reason: str, source: str | None = None) -> None:
        self.field = field
        self.value = value
        self.reason = reason
        self.source = source
        where = f" (in {source})" if source else ""
        super().__init__(f"{field} = {value!r}{where}: {reason}")

    def __reduce__(self):
        """Rebuilt from its fields, so that an error raised in a worker process arrives intact."""
        return (type(self), (self.field, self.value, self.reason, self.source))


class SimulationError(BayesvalError, RuntimeError):
    """A simulation could not be run at all (for single diverged samples see the result's flags)."""
