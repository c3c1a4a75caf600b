"""Validation of the inputs shared by the hypothesis tests (data, family, ε, probabilities)."""

from __future__ import annotations

import numpy as np

from bayesval.errors import ParameterError
from bayesval.likelihood.base import Family


def as_data(y, source: str = "argument") -> np.ndarray:
    """``y`` as a finite 1-D float array with at least two values, else ParameterError."""
    try:
        arr = np.asarray(y, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError("y", y, "must be a 1-D array of numbers", source) from None
    if arr.ndim != 1 or arr.size < 2:
        raise ParameterError("y", f"shape {arr.shape}", "must be 1-D with at least 2 values", source)
    bad = ~np.isfinite(arr)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ParameterError(f"y[{i}]", float(arr[i]), f"must be finite ({int(bad.sum())} non-finite values)",
                             source)
    return arr


def as_family(family) -> Family:
    """A :class:`Family` instance, or one looked up by its scipy.stats name."""
    if isinstance(family, Family):
        return family
    from bayesval.likelihood.families import get_family

    return get_family(str(family))


def as_eps(eps, source: str = "argument") -> float:
    """The ROPE upper limit ε ∈ (0, 1) (Table 5.4), else ParameterError."""
    try:
        v = float(eps)
    except (TypeError, ValueError):
        raise ParameterError("eps", eps, "must be a number in (0, 1)", source) from None
    if not (0.0 < v < 1.0):
        raise ParameterError("eps", eps, "must lie in (0, 1): θ_l has the prior U(0, 1)", source)
    return v

def check_count(name: str, value, low: int, source: str = "argument") -> int:
    """``value`` as an integer ≥ ``low`` (a number of draws, of families), else ParameterError."""
    if isinstance(value, bool) or not (isinstance(value, int | np.integer) and value >= low):
        raise ParameterError(name, value, f"must be an integer ≥ {low}", source)
    return int(value)


def check_probabilities(source: str = "argument", **values: float) -> tuple[float, ...]:
    """:func:`check_probability` of each keyword (``hdi_prob=…, prior_h0=…, threshold=…``), in order."""
    return tuple(check_probability(name, v, source) for name, v in values.items())


def check_probability(name: str, value: float, source: str = "argument") -> float:
    """``value`` as a float in the open interval (0, 1), else ParameterError naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, value, "must be a number in (0, 1)", source) from None
    if not (0.0 < v < 1.0):
        raise ParameterError(name, value, "must lie in the open interval (0, 1)", source)
    return v
