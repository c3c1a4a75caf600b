"""Parameters of the abstract single-track tractor-semitrailer model (thesis §3.2, Table 5.1).

Names follow the thesis's nomenclature in ASCII. Unit 1 is the tractor, unit 2 the semitrailer;
``lij`` is the longitudinal distance [m] of axle j of unit i from that unit's CoG (front axle ahead,
rear axles behind), ``lc12`` the distance of the fifth wheel behind the tractor CoG and ``lc21`` the
distance of the king pin ahead of the semitrailer CoG [m]. ``Ccyij`` is the axle's cornering
coefficient [1/rad]: axle cornering stiffness C_y = Ccy · F_z (Eq. 3.13).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

from bayesval.errors import ParameterError

G = 9.81  # gravitational acceleration [m/s²]

#: Table 5.1 units, by parameter name.
UNITS: dict[str, str] = {
    "m1": "kg", "m2": "kg", "Izz1": "kg m^2", "Izz2": "kg m^2",
    "l11": "m", "l12": "m", "l21": "m", "l22": "m", "l23": "m", "lc12": "m", "lc21": "m",
    "Ccy11": "1/rad", "Ccy12": "1/rad", "Ccy21": "1/rad", "Ccy22": "1/rad", "Ccy23": "1/rad",
}


@dataclass(frozen=True)
class AbstractParams:
    """Abstract-model parameters; defaults are the calibrated values of Table 5.1 (TC1)."""

    m1: float = 7318.2
    m2: float = 7030.0
    Izz1: float = 26264.0
    Izz2: float = 82661.0
    l11: float = 1.00
    l12: float = 2.70
    l21: float = 1.36
    l22: float = 2.66
    l23: float = 3.96
    lc12: float = 2.12
    lc21: float = 5.44
    Ccy11: float = 5.32
    Ccy12: float = 6.13
    Ccy21: float = 6.15
    Ccy22: float = 6.15
    Ccy23: float = 6.15

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, source: str | None = None) -> None:
        """Raise :class:`ParameterError` naming the first parameter that is not finite and > 0."""
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
                raise ParameterError(f.name, v, f"must be a finite number > 0 [{UNITS[f.name]}]", source)

    def with_overrides(self, source: str | None = None, **overrides: float) -> AbstractParams:
        """A copy with some parameters replaced; unknown names raise :class:`ParameterError`."""
        known = {f.name for f in fields(self)}
        for name in overrides:
            if name not in known:
                raise ParameterError(name, overrides[name], f"unknown parameter; known: {sorted(known)}",
                                     source)
        new = replace(self, **{k: float(v) for k, v in overrides.items()})
        new.validate(source)
        return new

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def parse_assignments(items: list[str] | None, source: str = "--set") -> dict[str, float]:
    """Parse ``["Ccy11=10.64", ...]`` into a dict, with errors that name the bad item."""
    out: dict[str, float] = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ParameterError(item, item, "expected NAME=VALUE", source)
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise ParameterError(name.strip(), value, "value is not a number", source) from None
    return out
