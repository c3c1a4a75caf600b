"""Parameters of the open reference ("implementation") tractor-semitrailer model.

Unit 1 is the tractor, unit 2 the semitrailer. Longitudinal positions are measured from each unit's
reference point O_i, its zero-payload centre of gravity, exactly as the ``l`` values of Table 5.1;
heights are above the ground. Axles are numbered as the thesis does: 11 steer, 12 drive, 21–23 the
tridem. Every field gives its units and where its value comes from; ``docs/reference-model.md`` has
the table and the reasoning.

Sources
-------
[T]   The thesis, Table 5.1 (geometry, zero-payload masses and yaw inertias, cornering coefficients)
      and §5.2.1 (payload 0–24 t, 30 km/h, P speed controller K = 10).
[F86] Fancher, Ervin, Winkler, Gillespie: *A Factbook of the Mechanical Properties of the Components
      for Single-Unit and Articulated Heavy Trucks*, UMTRI-86-12 (1986) — ranges of unsprung masses,
      suspension roll stiffness, roll-centre heights and fifth-wheel roll stiffness of heavy trucks.
      The values below are representative picks inside those ranges, not measurements of one vehicle.
[MF]  Goodyear G275 MSA 335/65R22.5 MF-Tyre 5.0 property file (see :mod:`bayesval.vehicles.tyres`).
[P12] Pacejka, *Tire and Vehicle Dynamics*, 3rd ed. (2012): relaxation length of the order of the
      tyre radius (ch. 5, 7); the rolling-resistance and drag values are common textbook values
      for a European 40 t tractor-semitrailer (e.g. Wong, *Theory of Ground Vehicles*, 4th ed.).
[EU]  EU Directive 96/53/EC dimensions: 2.55 m body width, 13.6 m loading length; a 1.15 m fifth
      wheel is the standard height for a 4 m high combination.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import ClassVar

import numpy as np

from bayesval.errors import ParameterError
from bayesval.vehicles import validation
from bayesval.vehicles.params import TABLE_5_1, UNITS, G
from bayesval.vehicles.tyres import MagicFormulaLateral, cornering_stiffness

#: name -> (units, source, description); the single place the documentation table is built from.
FIELD_DOCS: dict[str, tuple[str, str, str]] = {
    "m1": (UNITS["m1"], "T", "tractor mass at zero payload (incl. unsprung masses)"),
    "m2": (UNITS["m2"], "T", "semitrailer mass at zero payload (incl. unsprung masses)"),
    "Izz1": (UNITS["Izz1"], "T", "tractor yaw inertia about O1"),
    "Izz2": (UNITS["Izz2"], "T", "empty semitrailer yaw inertia about O2"),
    "l11": (UNITS["l11"], "T", "steer axle ahead of O1"),
    "l12": (UNITS["l12"], "T", "drive axle behind O1"),
    "lc12": (UNITS["lc12"], "T", "fifth wheel behind O1"),
    "l21": (UNITS["l21"], "T", "first tridem axle behind O2"),
    "l22": (UNITS["l22"], "T", "second tridem axle behind O2 (1.3 m spacing)"),
    "l23": (UNITS["l23"], "T", "third tridem axle behind O2"),
    "lc21": (UNITS["lc21"], "T", "king pin ahead of O2"),
    "Ccy11": (UNITS["Ccy11"], "T", "steer-axle cornering coefficient at zero payload (calibration target)"),
    "Ccy12": (UNITS["Ccy12"], "T", "drive-axle cornering coefficient at zero payload (calibration target)"),
    "Ccy2": (UNITS["Ccy21"], "T", "tridem-axle cornering coefficient at zero payload (calibration target)"),
    "track11": ("m", "F86", "steer-axle track (wheel centres)"),
    "track12": ("m", "F86", "drive-axle track (centres of the dual pairs)"),
    "track2": ("m", "F86", "tridem-axle track (centres of the dual pairs)"),
    "m_unsprung11": ("kg", "F86", "steer-axle unsprung mass"),
    "m_unsprung12": ("kg", "F86", "drive-axle unsprung mass"),
    "m_unsprung2": ("kg", "F86", "unsprung mass of each tridem axle"),
    "h_cg1": ("m", "F86", "tractor sprung-mass CoG height"),
    "Ixx1": ("kg m^2", "F86", "tractor sprung-mass roll inertia about its own CoG"),
    "h_cg2": ("m", "F86", "empty semitrailer sprung-mass CoG height"),
    "Ixx2": ("kg m^2", "F86", "empty semitrailer sprung-mass roll inertia about its own CoG"),
    "h_rc11": ("m", "F86", "steer-axle roll-centre height"),
    "h_rc12": ("m", "F86", "drive-axle roll-centre height"),
    "h_rc2": ("m", "F86", "tridem-axle roll-centre height"),
    "h_fifth_wheel": ("m", "EU", "fifth-wheel (coupling) height"),
    "k_roll11": ("N m/rad", "F86", "steer-axle suspension roll stiffness"),
    "k_roll12": ("N m/rad", "F86", "drive-axle suspension roll stiffness"),
    "k_roll2": ("N m/rad", "F86", "suspension roll stiffness of each tridem axle"),
    "c_roll11": ("N m s/rad", "F86", "steer-axle roll damping"),
    "c_roll12": ("N m s/rad", "F86", "drive-axle roll damping"),
    "c_roll2": ("N m s/rad", "F86", "roll damping of each tridem axle"),
    "k_roll_fifth": ("N m/rad", "F86", "fifth-wheel roll coupling stiffness"),
    "c_roll_fifth": ("N m s/rad", "F86", "fifth-wheel roll coupling damping"),
    "payload_max": ("kg", "T", "payload at payload_fraction = 1 (24 t, §5.2.1)"),
    "payload_position": ("m", "EU", "payload centroid behind the king pin (middle of a 13 m load)"),
    "payload_length": ("m", "EU", "length of the (uniform, box-shaped) load"),
    "payload_width": ("m", "EU", "width of the load"),
    "payload_height": ("m", "EU", "height of the load (for its roll inertia)"),
    "payload_cog_height": ("m", "EU", "payload CoG height above the ground"),
    "mu_road": ("-", "MF", "tyre-road friction coefficient at the nominal load (dry asphalt)"),
    "relaxation_length": ("m", "P12", "lateral relaxation length of every tyre (0: no lag)"),
    "rolling_resistance": ("-", "P12", "rolling-resistance coefficient"),
    "drag_area": ("m^2", "P12", "aerodynamic drag area Cd*A"),
    "air_density": ("kg/m^3", "P12", "air density"),
    "speed_gain": ("1/s", "T", "P speed controller gain K: drive force = K * m_total * (v_ref - vx)"),
    "roll_limit": ("rad", "-", "|roll angle| beyond which a sample counts as rolled over (failed)"),
    "rigid_roll": ("bool", "-", "reduction switch: lock both roll DOFs at zero"),
    "linear_tyres": ("bool", "-", "reduction switch: Fy = Ky(static load) * slip, no load/friction effects"),
    "small_angle_slip": ("bool", "-", "reduction switch: slip = delta - (vy + x r)/vx (Eq. 3.14)"),
}

_BOOL_FIELDS = ("rigid_roll", "linear_tyres", "small_angle_slip")
_MAY_BE_ZERO = ("relaxation_length", "rolling_resistance", "drag_area", "air_density", "c_roll11",
                "c_roll12", "c_roll2", "c_roll_fifth", "m_unsprung11", "m_unsprung12", "m_unsprung2",
                "payload_max", "payload_position", "speed_gain")


@dataclass(frozen=True)
class ReferenceParams:
    """All parameters of :class:`bayesval.vehicles.reference.ReferenceModel` (units in FIELD_DOCS)."""

    # --- Table 5.1 (zero payload), from its one source in bayesval.vehicles.params ------------
    m1: float = TABLE_5_1["m1"]
    m2: float = TABLE_5_1["m2"]
    Izz1: float = TABLE_5_1["Izz1"]
    Izz2: float = TABLE_5_1["Izz2"]
    l11: float = TABLE_5_1["l11"]
    l12: float = TABLE_5_1["l12"]
    lc12: float = TABLE_5_1["lc12"]
    l21: float = TABLE_5_1["l21"]
    l22: float = TABLE_5_1["l22"]
    l23: float = TABLE_5_1["l23"]
    lc21: float = TABLE_5_1["lc21"]
    Ccy11: float = TABLE_5_1["Ccy11"]
    Ccy12: float = TABLE_5_1["Ccy12"]
    Ccy2: float = TABLE_5_1["Ccy21"]  # Table 5.1 gives the three tridem axles one value
    # --- two-track geometry, masses, heights ----------------------------------------------------
    track11: float = 2.05
    track12: float = 1.85
    track2: float = 1.85
    m_unsprung11: float = 570.0
    m_unsprung12: float = 1130.0
    m_unsprung2: float = 680.0
    h_cg1: float = 1.10
    Ixx1: float = 3500.0
    h_cg2: float = 1.40
    Ixx2: float = 6000.0
    h_rc11: float = 0.55
    h_rc12: float = 0.80
    h_rc2: float = 0.75
    h_fifth_wheel: float = 1.15
    # --- suspension roll ------------------------------------------------------------------------
    k_roll11: float = 4.5e5
    k_roll12: float = 1.5e6
    k_roll2: float = 1.1e6
    c_roll11: float = 2.0e4
    c_roll12: float = 5.0e4
    c_roll2: float = 3.5e4
    k_roll_fifth: float = 3.0e6
    c_roll_fifth: float = 2.0e4
    # --- payload (payload_fraction is per sample) -----------------------------------------------
    payload_max: float = 24000.0
    payload_position: float = 5.2
    payload_length: float = 13.0
    payload_width: float = 2.40
    payload_height: float = 1.50
    payload_cog_height: float = 2.00
    # --- tyres, resistances, speed control ------------------------------------------------------
    mu_road: float = 0.80
    relaxation_length: float = 0.60
    rolling_resistance: float = 0.006
    drag_area: float = 6.0
    air_density: float = 1.2
    speed_gain: float = 10.0
    roll_limit: float = 0.35
    # --- reduction switches (see the reduction check in the tests) ------------------------------
    rigid_roll: bool = False
    linear_tyres: bool = False
    small_angle_slip: bool = False
    tyre: MagicFormulaLateral = field(default_factory=MagicFormulaLateral)

    def __post_init__(self) -> None:
        """Check every field (ParameterError naming it) and store numbers as floats, flags as bools."""
        if not isinstance(self.tyre, MagicFormulaLateral):
            raise ParameterError("tyre", self.tyre, "must be a MagicFormulaLateral")
        for f in fields(self):
            if f.name == "tyre":
                continue
            v = getattr(self, f.name)
            if f.name in _BOOL_FIELDS:
                v = validation.checked_flag(f.name, v)
            else:
                v = validation.checked_number(f.name, v, units=FIELD_DOCS[f.name][0], minimum=0.0,
                                              inclusive=f.name in _MAY_BE_ZERO)
            object.__setattr__(self, f.name, v)
        if not self.l21 < self.l22 < self.l23:
            raise ParameterError("l21/l22/l23", (self.l21, self.l22, self.l23), "need l21 < l22 < l23")
        if not self.lc12 < self.l12:
            raise ParameterError("lc12", self.lc12, f"fifth wheel must be ahead of the drive axle (l12 = "
                                 f"{self.l12} m)")
        if self.m_unsprung11 + self.m_unsprung12 >= self.m1:
            raise ParameterError("m_unsprung11", self.m_unsprung11, "unsprung masses exceed m1")
        if 3 * self.m_unsprung2 >= self.m2:
            raise ParameterError("m_unsprung2", self.m_unsprung2, "unsprung masses exceed m2")
        if not self.payload_position < self.lc21 + self.l22:
            raise ParameterError("payload_position", self.payload_position,
                                 "payload centroid must be ahead of the tridem centre")

    def with_overrides(self, source: str | None = None, **overrides: float | bool) -> ReferenceParams:
        """A copy with some parameters replaced; unknown names and inadmissible values raise
        :class:`ParameterError` naming ``source``."""
        return validation.with_overrides(self, source, overrides, exclude=frozenset({"tyre"}))

    def as_dict(self) -> dict[str, float | bool]:
        d = asdict(self)
        d.pop("tyre")
        return d

    # ----------------------------------------------------------------------------------------------
    def static_axle_loads(self, payload_fraction, payload_position=None, lc12=None) -> np.ndarray:
        """Static axle loads [N], shape (..., 5) in axle order 11, 12, 21, 22, 23; ``payload_position``
        and the fifth wheel's ``lc12`` [m] default to the parameters' values.

        Equilibrium of the semitrailer (vertical forces and pitch moment about the king pin) with
        equal load sharing in the tridem (a load-equalising suspension, so its resultant acts at the
        middle axle, l22) gives the king-pin load; the tractor's two axles then carry its own weight
        plus the fifth-wheel load by lever rule. Payload therefore moves load onto the tractor.
        """
        p = np.asarray(payload_fraction, float)
        xp = self.lc21 - (self.payload_position if payload_position is None
                          else np.asarray(payload_position, float))
        mp = p * self.payload_max
        w2 = (self.m2 + mp) * G
        x_cg2 = mp * xp / (self.m2 + mp)                    # laden CoG ahead of O2 [m]
        f5 = w2 * (x_cg2 + self.l22) / (self.lc21 + self.l22)
        f_tridem = (w2 - f5) / 3.0
        w1 = self.m1 * G
        lc12 = self.lc12 if lc12 is None else np.asarray(lc12, float)
        f11 = (w1 * self.l12 + f5 * (self.l12 - lc12)) / (self.l11 + self.l12)
        f12 = w1 + f5 - f11
        return np.stack(np.broadcast_arrays(f11, f12, f_tridem, f_tridem, f_tridem), axis=-1)

    def fifth_wheel_load(self, payload_fraction, payload_position=None, lc12=None) -> np.ndarray:
        """Static vertical king-pin load [N] (semitrailer weight minus its tridem loads)."""
        fz = self.static_axle_loads(payload_fraction, payload_position, lc12)
        w2 = (self.m2 + np.asarray(payload_fraction, float) * self.payload_max) * G
        return w2 - fz[..., 2:].sum(-1)

    #: tyres per wheel position (single steer tyres, dual tyres elsewhere), axle order 11..23
    TYRES_PER_SIDE: ClassVar[tuple[int, ...]] = (1, 2, 2, 2, 2)

    def ky_scales(self) -> np.ndarray:
        """Cornering-stiffness scale factor LKY per axle (5,), calibrated so that at zero payload each
        axle's cornering stiffness divided by its static load equals Ccy11, Ccy12, Ccy2 (Table 5.1)."""
        fz0 = self.static_axle_loads(0.0)
        target = np.array([self.Ccy11, self.Ccy12, self.Ccy2, self.Ccy2, self.Ccy2])
        n = 2 * np.array(self.TYRES_PER_SIDE)                     # tyres per axle
        ky_unscaled = n * cornering_stiffness(fz0 / n, self.tyre)
        return target * fz0 / ky_unscaled
