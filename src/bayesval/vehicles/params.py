"""Parameters of the abstract single-track tractor-semitrailer model (thesis §3.2, Table 5.1).

Names follow the thesis's nomenclature in ASCII. Unit 1 is the tractor, unit 2 the semitrailer;
``lij`` is the longitudinal distance [m] of axle j of unit i from that unit's CoG (front axle ahead,
rear axles behind), ``lc12`` the distance of the fifth wheel behind the tractor CoG and ``lc21`` the
distance of the king pin ahead of the semitrailer CoG [m]. ``Ccyij`` is the axle's cornering
coefficient [1/rad]: axle cornering stiffness C_y = Ccy · F_z (Eq. 3.13).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

from bayesval.errors import ParameterError
from bayesval.vehicles import validation

G = 9.81  # gravitational acceleration [m/s²]

#: Table 5.1 (calibrated for TC1): geometry, zero-payload masses and yaw inertias, axle cornering
#: coefficients. The one source of these values for both vehicle models.
TABLE_5_1: dict[str, float] = {
    "m1": 7318.2, "m2": 7030.0, "Izz1": 26264.0, "Izz2": 82661.0,
    "l11": 1.00, "l12": 2.70, "l21": 1.36, "l22": 2.66, "l23": 3.96, "lc12": 2.12, "lc21": 5.44,
    "Ccy11": 5.32, "Ccy12": 6.13, "Ccy21": 6.15, "Ccy22": 6.15, "Ccy23": 6.15,
}

#: Table 5.1 units, by parameter name.
UNITS: dict[str, str] = {
    "m1": "kg", "m2": "kg", "Izz1": "kg m^2", "Izz2": "kg m^2",
    "l11": "m", "l12": "m", "l21": "m", "l22": "m", "l23": "m", "lc12": "m", "lc21": "m",
    "Ccy11": "1/rad", "Ccy12": "1/rad", "Ccy21": "1/rad", "Ccy22": "1/rad", "Ccy23": "1/rad",
}


@dataclass(frozen=True)
class AbstractParams:
    """Abstract-model parameters; defaults are the calibrated values of Table 5.1 (TC1).

    Every field must be a finite number > 0; anything else raises :class:`ParameterError` at
    construction.
    """

    m1: float = TABLE_5_1["m1"]
    m2: float = TABLE_5_1["m2"]
    Izz1: float = TABLE_5_1["Izz1"]
    Izz2: float = TABLE_5_1["Izz2"]
    l11: float = TABLE_5_1["l11"]
    l12: float = TABLE_5_1["l12"]
    l21: float = TABLE_5_1["l21"]
    l22: float = TABLE_5_1["l22"]
    l23: float = TABLE_5_1["l23"]
    lc12: float = TABLE_5_1["lc12"]
    lc21: float = TABLE_5_1["lc21"]
    Ccy11: float = TABLE_5_1["Ccy11"]
    Ccy12: float = TABLE_5_1["Ccy12"]
    Ccy21: float = TABLE_5_1["Ccy21"]
    Ccy22: float = TABLE_5_1["Ccy22"]
    Ccy23: float = TABLE_5_1["Ccy23"]

    def __post_init__(self) -> None:
        for f in fields(self):
            value = validation.checked_number(f.name, getattr(self, f.name), units=UNITS[f.name], minimum=0.0)
            object.__setattr__(self, f.name, value)  # stored as a plain float

    def with_overrides(self, source: str | None = None, **overrides: float) -> AbstractParams:
        """A copy with some parameters replaced; unknown names and inadmissible values raise
        :class:`ParameterError` naming ``source``."""
        return validation.with_overrides(self, source, overrides)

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
