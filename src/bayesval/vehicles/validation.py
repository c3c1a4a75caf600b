"""Checks the vehicle parameter dataclasses run at construction.

Every inadmissible value raises :class:`bayesval.errors.ParameterError` naming the field, the value
and, where known, the source it came from; never a bare ``TypeError`` or ``ValueError``. Accepted
values are stored as plain Python ``float``/``bool``, whatever numeric type they came in as.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import fields, replace
from typing import TypeVar

import numpy as np

from bayesval.errors import ParameterError

P = TypeVar("P")


def checked_number(name: str, value: object, source: str | None = None, *, units: str = "",
                   minimum: float | None = None, inclusive: bool = False) -> float:
    """``value`` as a float if it is a finite real number (not a bool, not a string) and, with
    ``minimum``, > ``minimum`` (>= with ``inclusive``); else :class:`ParameterError`."""
    unit = f" [{units}]" if units else ""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise ParameterError(name, value, f"must be a number{unit}", source)
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(name, value, f"must be finite{unit}", source)
    if minimum is not None and (v < minimum if inclusive else v <= minimum):
        raise ParameterError(name, value, f"must be {'>=' if inclusive else '>'} {minimum:g}{unit}", source)
    return v


def checked_flag(name: str, value: object, source: str | None = None) -> bool:
    """``value`` as a bool: ``True``/``False`` or a number equal to 1/0 (as ``--set NAME=1`` gives);
    else :class:`ParameterError`."""
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, numbers.Real) and value in (0, 1):
        return bool(value)
    raise ParameterError(name, value, "must be true or false", source)


def with_overrides(params: P, source: str | None, overrides: dict[str, object],
                   exclude: frozenset[str] = frozenset()) -> P:
    """A copy of the frozen dataclass ``params`` with ``overrides`` replaced, validated by its
    construction; unknown names (and those in ``exclude``) and inadmissible values raise
    :class:`ParameterError` naming ``source``."""
    known = {f.name for f in fields(params)} - exclude
    for name, value in overrides.items():
        if name not in known:
            raise ParameterError(name, value, f"unknown parameter; known: {sorted(known)}", source)
    try:
        return replace(params, **overrides)
    except ParameterError as exc:  # raised by the construction, which does not know the source
        raise ParameterError(exc.field, exc.value, exc.reason, source or exc.source) from None
