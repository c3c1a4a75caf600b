"""Parameters of the abstract single-track tractor-semitrailer model (thesis §3.2, Table 5.1).

Names follow the thesis's nomenclature in ASCII. Unit 1 is the tractor, unit 2 the semitrailer;
``lij`` is the longitudinal distance [m] of axle j of unit i from that unit's CoG (front axle ahead,
rear axles behind), ``lc12`` the distance of the fifth wheel behind the tractor CoG and ``lc21`` the
distance of the king pin ahead of the semitrailer CoG [m]. ``Ccyij`` is the axle's cornering
coefficient [1/rad]: axle cornering stiffness C_y = Ccy · F_z (Eq. 3.13).

``kij`` [-] is the axle's load sensitivity of its cornering coefficient, an extension of the thesis's
model: Ccy_ij(F_z,ij) = Ccy_ij · (1 + k_ij · (F_z,ij / F_z,ij,0 − 1)), with F_z,ij the axle's static
normal load and F_z,ij,0 its static load at zero payload (:func:`load_scaled_coefficients`). k < 0
makes the coefficient fall with load (load-degressive tyre cornering stiffness), k = 0 (the
default) is the thesis's model exactly.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np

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
    "k11": "-", "k12": "-", "k21": "-", "k22": "-", "k23": "-",
}

#: axle names in ``AXLES`` order (:mod:`bayesval.vehicles.outputs`), their cornering coefficients and
#: the load sensitivities of those coefficients (module docstring); k = 0 is the thesis's model.
AXLE_IDS: tuple[str, ...] = ("11", "12", "21", "22", "23")
CORNERING: tuple[str, ...] = tuple(f"Ccy{a}" for a in AXLE_IDS)
LOAD_SENSITIVITY: tuple[str, ...] = tuple(f"k{a}" for a in AXLE_IDS)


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
    k11: float = 0.0
    k12: float = 0.0
    k21: float = 0.0
    k22: float = 0.0
    k23: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            # a load sensitivity may have either sign: whether the coefficient stays positive depends on
            # the loads, checked where they are known (load_scaled_coefficients)
            minimum = None if f.name in LOAD_SENSITIVITY else 0.0
            value = validation.checked_number(f.name, getattr(self, f.name), units=UNITS[f.name],
                                              minimum=minimum)
            object.__setattr__(self, f.name, value)  # stored as a plain float

    def with_overrides(self, source: str | None = None, **overrides: float) -> AbstractParams:
        """A copy with some parameters replaced; unknown names and inadmissible values raise
        :class:`ParameterError` naming ``source``."""
        return validation.with_overrides(self, source, overrides)

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def load_scaled_coefficients(ccy: np.ndarray, k: np.ndarray, fz: np.ndarray, fz0: np.ndarray,
                             source: str | None = None) -> np.ndarray:
    """Cornering coefficients at the axles' static loads [1/rad], (n, 5):
    Ccy_i(F_z,i) = Ccy_i · (1 + k_i · (F_z,i / F_z,i,0 − 1)) (module docstring).

    ``ccy``, ``k`` (n|1, 5) in ``AXLE_IDS`` order, ``fz`` (n|1, 5) static axle loads [N], ``fz0`` (1|n, 5)
    zero-payload static loads [N]. A coefficient that is not > 0 (a k too negative for the load, or
    too positive for a load below F_z,0) raises :class:`ParameterError` naming the k, its value, the
    sample and the admissible bound at that load.
    """
    ccy, k, fz, fz0 = (np.asarray(a, dtype=float) for a in (ccy, k, fz, fz0))
    ratio = fz / fz0
    out = ccy * (1.0 + k * (ratio - 1.0))
    bad = np.argwhere(~(out > 0))
    if bad.size:
        i, j = (int(b) for b in bad[0])
        kk = float(np.broadcast_to(k, out.shape)[i, j])
        r = float(np.broadcast_to(ratio, out.shape)[i, j])
        bound = (f"; at this load k{AXLE_IDS[j]} must be {'>' if r > 1 else '<'} {1.0 / (1.0 - r):.4g}"
                 if np.isfinite(r) and r != 1 else "")
        raise ParameterError(
            LOAD_SENSITIVITY[j], kk,
            f"gives the cornering coefficient Ccy{AXLE_IDS[j]} · (1 + k · (Fz/Fz0 − 1)) = "
            f"{float(out[i, j]):.4g} <= 0 at sample {i} (Fz/Fz0 = {r:.4g}){bound}", source)
    return out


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
