"""Magic-Formula lateral tyre force with load-dependent cornering stiffness and friction.

Pure lateral slip, zero camber, Magic Formula 5.2 (Pacejka, *Tire and Vehicle Dynamics*, 3rd ed.,
2012, §4.3.2, Eqs. 4.E19–4.E30)::

    dfz = (Fz − Fz0) / Fz0                                    normalised load change [-]
    Ky  = PKY1 · Fz0 · sin(2 atan(Fz / (PKY2 · Fz0))) · LKY    cornering stiffness [N/rad]
    mu  = (PDY1 + PDY2 · dfz) · LMUY                           friction coefficient [-]
    D   = mu · Fz,  C = PCY1,  E = min(PEY1 + PEY2 · dfz, 1),  B = Ky / (C · D)
    Fy  = D · sin(C · atan(B·a − E · (B·a − atan(B·a))))       lateral force [N] at slip angle a [rad]

``sin(2 atan x)`` is evaluated as the identical ``2x / (1 + x²)``. Signs: a positive slip angle gives a
positive force (the file's W-axis signs of PKY1, PDY1, PDY2 are flipped accordingly). The terms that
make a single tyre left/right asymmetric (horizontal/vertical shifts PHY*, PVY* and the sign-of-slip
curvature term PEY3) are left out, so a vehicle on these tyres is mirror symmetric; on a real axle the
mirrored mounting of left and right tyres cancels them to first order.

Default coefficients: Goodyear G275 MSA 335/65R22.5 truck tyre at 6.5 bar (95 psi), MF-Tyre 5.0
property file fitted to Calspan flat-track measurements (2010), as distributed with the open-source
Project Chrono vehicle data (``feda/tires/335_65R22_5_G275MSA_95psi.tir``). It is a 22.5-inch
heavy-truck tyre of the load class of a 315/80R22.5. Each axle's cornering stiffness is then scaled
with LKY (the Magic Formula's own scaling factor) so that the zero-payload axle cornering coefficients
equal Table 5.1 of the thesis (see :mod:`bayesval.vehicles.reference_params`).

All kernels are ``numba.njit`` scalar functions (called inside the reference model's compiled
right-hand side); :func:`lateral_force` and friends are NumPy-vectorised wrappers for tests and
analysis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numba import njit

from bayesval.vehicles import validation

# index of each coefficient in the packed array the compiled kernels take
FZ0, PCY1, PDY1, PDY2, PEY1, PEY2, PKY1, PKY2 = range(8)
N_COEFFS = 8


@dataclass(frozen=True)
class MagicFormulaLateral:
    """Lateral pure-slip Magic-Formula coefficients of one tyre (see the module docstring).

    Defaults: Goodyear G275 MSA 335/65R22.5 at 6.5 bar (MF-Tyre 5.0 file, Calspan data, 2010),
    W-axis signs converted to "positive slip → positive force".
    """

    FNOMIN: float = 29912.0   # nominal wheel load Fz0 [N]
    PCY1: float = 0.54764     # shape factor C [-]
    PDY1: float = 1.1188      # friction mu at Fz0 on the test surface [-]
    PDY2: float = -0.072812   # variation of mu with load [-] (mu falls as load rises)
    PEY1: float = 0.056372    # curvature E at Fz0 [-]
    PEY2: float = -0.065607   # variation of E with load [-]
    PKY1: float = 9.5432      # maximum of Ky / Fz0 [1/rad]
    PKY2: float = 2.4559      # load (in units of Fz0) at which Ky peaks [-]

    #: coefficients that must be > 0 (the others need only be finite): the nominal load, the shape
    #: factor, the friction at Fz0 and both cornering-stiffness coefficients
    POSITIVE = frozenset({"FNOMIN", "PCY1", "PDY1", "PKY1", "PKY2"})

    def __post_init__(self) -> None:
        """Check every coefficient (ParameterError naming it) and store it as a float."""
        for f in fields(self):
            value = validation.checked_number(f"tyre.{f.name}", getattr(self, f.name),
                                              minimum=0.0 if f.name in self.POSITIVE else None)
            object.__setattr__(self, f.name, value)

    def packed(self) -> np.ndarray:
        """Coefficients as the float64 array the compiled kernels index with FZ0, PCY1, …"""
        return np.array([self.FNOMIN, self.PCY1, self.PDY1, self.PDY2, self.PEY1, self.PEY2,
                         self.PKY1, self.PKY2], dtype=np.float64)


# --- sine and cosine in straight-line code (inlined, so the compiler can interleave the ten tyre
# evaluations of a right-hand side); absolute error < 1e-15 for |x| < 20 rad, growing ~4e-17 |x| ---
_PIO2_HI = 1.5707963267341256     # pi/2 split in two parts for an exact Cody-Waite reduction
_PIO2_LO = 6.077100506506192e-11
_TWO_OVER_PI = 0.6366197723675814


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _sin_kernel(r):
    """sin(r) for |r| <= pi/2 (Taylor series to r^19; remainder < 1e-19 for |r| <= pi/4 and
    < 3e-16 for |r| <= pi/2)."""
    r2 = r * r
    p = 1.0 / 121645100408832000.0
    p = 1.0 / 355687428096000.0 - r2 * p
    p = 1.0 / 1307674368000.0 - r2 * p
    p = 1.0 / 6227020800.0 - r2 * p
    p = 1.0 / 39916800.0 - r2 * p
    p = 1.0 / 362880.0 - r2 * p
    p = 1.0 / 5040.0 - r2 * p
    p = 1.0 / 120.0 - r2 * p
    p = 1.0 / 6.0 - r2 * p
    return r * (1.0 - r2 * p)


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _cos_kernel(r):
    """cos(r) for |r| <= pi/4 (Taylor series to r^20, remainder < 1e-20)."""
    r2 = r * r
    p = 1.0 / 2432902008176640000.0
    p = 1.0 / 6402373705728000.0 - r2 * p
    p = 1.0 / 20922789888000.0 - r2 * p
    p = 1.0 / 87178291200.0 - r2 * p
    p = 1.0 / 479001600.0 - r2 * p
    p = 1.0 / 3628800.0 - r2 * p
    p = 1.0 / 40320.0 - r2 * p
    p = 1.0 / 720.0 - r2 * p
    p = 1.0 / 24.0 - r2 * p
    p = 0.5 - r2 * p
    return 1.0 - r2 * p


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def sin_nb(x: float) -> float:
    """sin(x) [x in rad]: quadrant reduction by pi/2, then a short Taylor kernel."""
    k = math.floor(x * _TWO_OVER_PI + 0.5)
    r = (x - k * _PIO2_HI) - k * _PIO2_LO
    q = int(k) & 3
    if q == 0:
        return _sin_kernel(r)
    if q == 1:
        return _cos_kernel(r)
    if q == 2:
        return -_sin_kernel(r)
    return -_cos_kernel(r)


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def cos_nb(x: float) -> float:
    """cos(x) [x in rad]: quadrant reduction by pi/2, then a short Taylor kernel."""
    k = math.floor(x * _TWO_OVER_PI + 0.5)
    r = (x - k * _PIO2_HI) - k * _PIO2_LO
    q = int(k) & 3
    if q == 0:
        return _cos_kernel(r)
    if q == 1:
        return -_sin_kernel(r)
    if q == 2:
        return -_cos_kernel(r)
    return _sin_kernel(r)


# --- arctangent in straight-line code (Cephes ``atan``, S. L. Moshier: reduction to |w| <= 0.66 by
# atan x = pi/4 + atan((x - 1)/(x + 1)) or pi/2 - atan(1/x), then a degree 4/5 rational function in
# w²). Error <= 1 ulp over the whole real line, like the library call, but inlined: the library
# ``atan`` is an opaque call that costs most of a Magic-Formula evaluation ---
_T3P8 = 2.41421356237309504880    # tan(3 pi/8)
_MOREBITS = 6.123233995736765886130e-17   # pi/2 - float64(pi/2)


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def atan_nb(x: float) -> float:
    """atan(x) [rad] for any finite x (absolute and relative error <= 1 ulp)."""
    ax = abs(x)
    if ax > _T3P8:
        y0 = 0.5 * math.pi
        w = -1.0 / ax
        extra = _MOREBITS
    elif ax <= 0.66:
        y0 = 0.0
        w = ax
        extra = 0.0
    else:
        y0 = 0.25 * math.pi
        w = (ax - 1.0) / (ax + 1.0)
        extra = 0.5 * _MOREBITS
    z = w * w
    num = ((((-8.750608600031904122785e-1 * z - 1.615753718733365076637e1) * z
             - 7.500855792314704667340e1) * z - 1.228866684490136173410e2) * z
           - 6.485021904942025371773e1)
    den = (((((z + 2.485846490142306297962e1) * z + 1.650270098316988542046e2) * z
             + 4.328810604912902668951e2) * z + 4.853903996359136964868e2) * z
           + 1.945506571482613964144e2)
    r = y0 + (w * (z * num / den) + w + extra)
    return r if x >= 0.0 else -r


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def cornering_stiffness_nb(fz: float, tp: np.ndarray, lky: float) -> float:
    """Cornering stiffness Ky(Fz) [N/rad] of one tyre at load ``fz`` [N] (MF 5.2, Eq. 4.E25)."""
    if fz <= 0.0:
        return 0.0
    x = fz / (tp[PKY2] * tp[FZ0])
    return tp[PKY1] * tp[FZ0] * (2.0 * x / (1.0 + x * x)) * lky


@njit(cache=True, fastmath=True, error_model="numpy")
def friction_nb(fz: float, tp: np.ndarray, lmu: float) -> float:
    """Peak-friction coefficient mu_y(Fz) [-] (MF 5.2, Eq. 4.E23), scaled by ``lmu`` (LMUY)."""
    dfz = (fz - tp[FZ0]) / tp[FZ0]
    return (tp[PDY1] + tp[PDY2] * dfz) * lmu


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def mf_force_nb(alpha: float, fz: float, inv_fz0: float, c: float, pdy1: float, pdy2: float,
                pey1: float, pey2: float, ky_max: float, inv_fz_ky: float, lmu: float) -> float:
    """Lateral force Fy [N] from scalar coefficients (the hot path of the reference model).

    ``inv_fz0`` = 1/Fz0, ``c`` = PCY1, ``ky_max`` = PKY1 · Fz0 · LKY, ``inv_fz_ky`` = 1/(PKY2 · Fz0);
    one division besides the two arctangents.
    """
    if fz <= 0.0:
        return 0.0
    dfz = (fz - 1.0 / inv_fz0) * inv_fz0
    x = fz * inv_fz_ky
    d = (pdy1 + pdy2 * dfz) * lmu * fz
    e = min(pey1 + pey2 * dfz, 1.0)
    b = ky_max * 2.0 * x / ((1.0 + x * x) * c * d)       # B = Ky / (C D), Ky = ky_max sin(2 atan x)
    ba = b * alpha
    # outer arctangent by the addition theorem, atan z = atan w + atan((z - w)/(1 + z w)) with
    # w = B a: for the small curvature E of truck tyres the correction argument is small and a
    # short series replaces the second library call (exact to < 1e-16 for |q| < 0.1)
    atw = atan_nb(ba)
    z = ba - e * (ba - atw)
    q = (z - ba) / (1.0 + z * ba)
    if abs(q) < 0.1:
        q2 = q * q
        corr = q * (1.0 - q2 * (1.0 / 3.0 - q2 * (0.2 - q2 * (1.0 / 7.0 - q2 * (1.0 / 9.0 - q2 * (
            1.0 / 11.0 - q2 * (1.0 / 13.0 - q2 * (1.0 / 15.0))))))))
    else:
        corr = atan_nb(q)
    arg = c * (atw + corr)
    if c <= 1.0:            # |arg| < pi/2, where the Taylor kernel alone is exact to 3e-16
        return d * _sin_kernel(arg)
    return d * sin_nb(arg)


@njit(cache=True, fastmath=True, error_model="numpy")
def slope_ratio_nb(alpha: float, fz: float, tp: np.ndarray, lky: float, lmu: float) -> float:
    """Local slope of the force curve over the cornering stiffness, (∂Fy/∂α) / Ky(Fz) [-], of one tyre
    at slip ``alpha`` (tan of the slip angle) and load ``fz`` [N]: 1 at zero slip, 0 at a peak.

    From the Magic Formula (module docstring) with w = B α and z = w − E (w − atan w):
    ∂Fy/∂α = D C B cos(C atan z) ((1 − E) + E / (1 + w²)) / (1 + z²) and Ky = D C B, so the ratio
    is cos(C atan z) ((1 − E) + E / (1 + w²)) / (1 + z²). A wheel without load gives no force: 0.
    """
    if fz <= 0.0:
        return 0.0
    fz0 = tp[FZ0]
    dfz = (fz - fz0) / fz0
    c = tp[PCY1]
    d = (tp[PDY1] + tp[PDY2] * dfz) * lmu * fz
    e = min(tp[PEY1] + tp[PEY2] * dfz, 1.0)
    w = cornering_stiffness_nb(fz, tp, lky) / (c * d) * alpha
    z = w - e * (w - atan_nb(w))
    return cos_nb(c * atan_nb(z)) * ((1.0 - e) + e / (1.0 + w * w)) / (1.0 + z * z)


@njit(cache=True, fastmath=True, error_model="numpy")
def saturated_nb(alpha: float, fz: float, tp: np.ndarray, lky: float, lmu: float, kappa: float) -> bool:
    """:func:`slope_ratio_nb` ≤ ``kappa``: the tyre is saturated (a wheel without load counts).

    Where the force curve has no peak (C ≤ 1) a bound settles most calls without the arctangents:
    cos(C atan z) ≥ cos(C π/2), (1 − E) + E/(1 + w²) ≥ min(1, 1 − E) and |z| ≤ max(1, 1 − E) |w|
    (for E ≤ 1), so the ratio exceeds cos(C π/2) min(1, 1 − E) / (1 + max(1, 1 − E)² w²), with
    w = B α = Ky α / (C D) and Ky = PKY1 Fz0 LKY · 2x / (1 + x²); compared without dividing.
    """
    if fz <= 0.0:
        return True
    c = tp[PCY1]
    fz0 = tp[FZ0]
    dfz = (fz - fz0) / fz0
    cd = c * (tp[PDY1] + tp[PDY2] * dfz) * lmu * fz                 # C D [N]
    if c <= 1.0 and cd > 0.0:
        e = min(tp[PEY1] + tp[PEY2] * dfz, 1.0)
        x = fz / (tp[PKY2] * fz0)
        q = 1.0 + x * x
        zh = max(1.0, 1.0 - e) * tp[PKY1] * fz0 * lky * 2.0 * x * abs(alpha)   # |z| bound · C D (1 + x²)
        den = cd * q
        if cos_nb(0.5 * math.pi * c) * min(1.0, 1.0 - e) * den * den > kappa * (den * den + zh * zh):
            return False
    return slope_ratio_nb(alpha, fz, tp, lky, lmu) <= kappa


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def lateral_force_nb(alpha: float, fz: float, tp: np.ndarray, lky: float, lmu: float) -> float:
    """Lateral force Fy [N] of one tyre at slip ``alpha`` (tan of the slip angle) and load ``fz`` [N]."""
    return mf_force_nb(alpha, fz, 1.0 / tp[FZ0], tp[PCY1], tp[PDY1], tp[PDY2], tp[PEY1], tp[PEY2],
                       tp[PKY1] * tp[FZ0] * lky, 1.0 / (tp[PKY2] * tp[FZ0]), lmu)


def lateral_force(alpha, fz, tyre: MagicFormulaLateral | None = None, *, lky: float = 1.0,
                  lmu: float = 1.0) -> np.ndarray:
    """Vectorised lateral force Fy [N] at slip angles ``alpha`` [rad] and loads ``fz`` [N]."""
    tp = (tyre or MagicFormulaLateral()).packed()
    a, f = np.broadcast_arrays(np.asarray(alpha, float), np.asarray(fz, float))
    out = np.empty(a.shape)
    for idx in np.ndindex(a.shape):
        out[idx] = lateral_force_nb(a[idx], f[idx], tp, lky, lmu)
    return out


def slope_ratio(alpha, fz, tyre: MagicFormulaLateral | None = None, *, lky: float = 1.0,
                lmu: float = 1.0) -> np.ndarray:
    """Vectorised (∂Fy/∂α) / Ky [-] at slip angles ``alpha`` [rad] and loads ``fz`` [N]
    (:func:`slope_ratio_nb`)."""
    tp = (tyre or MagicFormulaLateral()).packed()
    a, f = np.broadcast_arrays(np.asarray(alpha, float), np.asarray(fz, float))
    out = np.empty(a.shape)
    for idx in np.ndindex(a.shape):
        out[idx] = slope_ratio_nb(a[idx], f[idx], tp, lky, lmu)
    return out


def cornering_stiffness(fz, tyre: MagicFormulaLateral | None = None, *, lky: float = 1.0) -> np.ndarray:
    """Vectorised cornering stiffness Ky [N/rad] at loads ``fz`` [N]."""
    tp = (tyre or MagicFormulaLateral()).packed()
    f = np.asarray(fz, float)
    return np.vectorize(lambda z: cornering_stiffness_nb(z, tp, lky), otypes=[float])(f)


def friction_coefficient(fz, tyre: MagicFormulaLateral | None = None, *, lmu: float = 1.0) -> np.ndarray:
    """Vectorised friction coefficient mu_y [-] at loads ``fz`` [N]."""
    tp = (tyre or MagicFormulaLateral()).packed()
    return np.vectorize(lambda z: friction_nb(z, tp, lmu), otypes=[float])(np.asarray(fz, float))
