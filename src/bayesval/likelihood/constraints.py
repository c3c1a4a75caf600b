"""Named sets of real numbers for the support of a likelihood family and the range of its
parameters, after numpyro's ``constraints`` (``support = constraints.positive``,
``arg_constraints = {"loc": constraints.real, "scale": constraints.positive}``).

Every constraint here is an interval of the real line, closed or open at each end; an infinite end
is always open, so ``real`` holds the finite numbers only, and NaN belongs to no constraint.

>>> positive.check(np.array([1.0, 0.0, np.nan]))
array([ True, False, False])
>>> str(open_interval(0, 1)), str(nonnegative)
('(0, 1)', '[0, ∞)')
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Constraint", "real", "positive", "nonnegative", "unit_interval", "open_unit_interval",
           "circular", "interval", "open_interval", "greater_than", "greater_than_eq"]


@dataclass(frozen=True)
class Constraint:
    """The interval from ``lower`` to ``upper``, each end closed or open (infinite ends are open)."""

    name: str
    lower: float = -np.inf
    upper: float = np.inf
    lower_closed: bool = False
    upper_closed: bool = False

    def __post_init__(self) -> None:
        if not self.lower < self.upper:
            raise ValueError(f"constraint {self.name}: lower {self.lower} must be below upper {self.upper}")
        # an infinite end is never part of the set
        object.__setattr__(self, "lower_closed", bool(self.lower_closed and np.isfinite(self.lower)))
        object.__setattr__(self, "upper_closed", bool(self.upper_closed and np.isfinite(self.upper)))

    def check(self, x) -> np.ndarray:
        """Elementwise membership (False for NaN and for ±inf)."""
        with np.errstate(invalid="ignore"):
            return self.member(np.asarray(x, dtype=float))

    def member(self, x: np.ndarray) -> np.ndarray:
        """:meth:`check` of a float array, without conversion (for hot loops)."""
        above = x >= self.lower if self.lower_closed else x > self.lower
        below = x <= self.upper if self.upper_closed else x < self.upper
        return above & below

    def interior(self, x) -> np.ndarray:
        """Elementwise membership of the open interval (lower, upper)."""
        x = np.asarray(x, dtype=float)
        with np.errstate(invalid="ignore"):
            return (x > self.lower) & (x < self.upper)

    def __str__(self) -> str:
        def end(v: float) -> str:
            return "∞" if v == np.inf else "−∞" if v == -np.inf else f"{v:g}"

        return (("[" if self.lower_closed else "(") + end(self.lower) + ", " + end(self.upper)
                + ("]" if self.upper_closed else ")"))


def interval(lower: float, upper: float) -> Constraint:
    """The closed interval [lower, upper]."""
    return Constraint(f"interval({lower:g}, {upper:g})", float(lower), float(upper), True, True)


def open_interval(lower: float, upper: float) -> Constraint:
    """The open interval (lower, upper)."""
    return Constraint(f"open_interval({lower:g}, {upper:g})", float(lower), float(upper), False, False)


def greater_than(lower: float) -> Constraint:
    """(lower, ∞)."""
    return Constraint(f"greater_than({lower:g})", float(lower), np.inf, False, False)


def greater_than_eq(lower: float) -> Constraint:
    """[lower, ∞)."""
    return Constraint(f"greater_than_eq({lower:g})", float(lower), np.inf, True, False)


#: the finite real numbers (−∞, ∞).
real = Constraint("real")
#: (0, ∞).
positive = Constraint("positive", 0.0, np.inf, False, False)
#: [0, ∞).
nonnegative = Constraint("nonnegative", 0.0, np.inf, True, False)
#: [0, 1].
unit_interval = Constraint("unit_interval", 0.0, 1.0, True, True)
#: (0, 1).
open_unit_interval = Constraint("open_unit_interval", 0.0, 1.0, False, False)
#: [−π, π], the angles of the von Mises distribution with scale 1.
circular = Constraint("circular", -np.pi, np.pi, True, True)
