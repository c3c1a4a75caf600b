"""The open reference ("implementation") model: a two-track tractor-semitrailer with roll.

Our open stand-in for the thesis's proprietary high-order model (§4.1, §4.2, §5.2.1); the equations,
degrees of freedom, parameters and limits are written out in ``docs/reference-model.md``.

Degrees of freedom per sample (22 states): ground position X, Y of the tractor reference point O1
and tractor heading psi1 [m, m, rad]; articulation theta = psi1 − psi2 [rad]; tractor longitudinal and
lateral speed u1, v1 [m/s] and yaw rate r1 [rad/s] in the tractor frame; semitrailer yaw rate r2
[rad/s]; roll angles phi1, phi2 [rad] and roll rates of the two sprung masses [rad/s]; and one lagged
lateral slip tan(alpha) [-] per wheel position (5 axles × left/right, first-order relaxation).

Physics, per unit i (Newton–Euler in the unit frame about its reference point O_i, the zero-payload
CoG of Table 5.1; sprung mass rolling about a horizontal roll axis)::

    m (u' − v r − c r²)            = ΣFx
    m (v' + u r + c r') − S phi''   = ΣFy
    I_O r' + m c (v' + u r) − P phi'' = ΣMz
    J phi'' − S (v' + u r) − P r'  = S g phi − Σk phi − Σc phi' ∓ M5

with c the laden CoG offset, S = Σ m_s h_s and P = Σ m_s x_s h_s the first moments of the sprung
masses about the roll axis, J their roll inertia about the roll axis and M5 the fifth-wheel roll
coupling moment. The fifth wheel is a holonomic joint: the hitch velocity (including the roll-induced
lateral motion of the hitch above the roll axes) is the same for both units; its force enters as a
Lagrange multiplier (Kane's method), eliminated per step through a 2×2 Schur complement. Tyre forces:
Magic Formula per wheel position (dual tyres share the side load), load-dependent via lateral load
transfer ΔFz = (k phi + c phi' + Fy h_rc)/track per axle, rolling resistance on every wheel,
aerodynamic drag, and a P speed controller: drive force K · m_total · (v_ref − u1) on the drive axle.

Integration: fixed-step classical RK4, compiled with numba and parallel over samples (``prange``).
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr
from numba import njit, prange

from bayesval.errors import ParameterError
from bayesval.manoeuvres import Manoeuvre
from bayesval.vehicles.integration import NONFINITE, make_rk4, steer_on_stage_grid
from bayesval.vehicles.outputs import AXLES, DEFAULT_DT, make_dataset
from bayesval.vehicles.params import G
from bayesval.vehicles.reference_params import ReferenceParams
from bayesval.vehicles.tyres import (
    FZ0,
    PCY1,
    PDY1,
    PDY2,
    PEY1,
    PEY2,
    PKY1,
    PKY2,
    cornering_stiffness,
    cos_nb,
    mf_force_nb,
    sin_nb,
)

N_STATE = 22
VX_MIN = 0.1  # [m/s] floor of |V_cx| in the slip definition (the model is not for standstill)
# state indices
IX, IY, IPSI, ITH, IU1, IV1, IR1, IR2, IPH1, IPH2, IDPH1, IDPH2, ISLIP = range(13)

# per-sample parameter layout: two unit blocks, five axle blocks, one global block
NU = 33          # unit block: 0..15 inverse mass matrix (u, v, r, phi'), then scalars, then
U_M, U_C, U_S, U_KSUM, U_CSUM, U_D = 16, 17, 18, 19, 20, 21
U_E = 22         # E = Minv A^T (4×2, row-major), A the unit's hitch-velocity Jacobian
U_K = 30         # K = A Minv A^T (k00, k01, k11)
UB = 0
NA = 10          # axle block:
A_FZ, A_KY, A_LKY, A_X, A_HALF, A_N, A_K, A_C, A_HRC, A_UNIT = range(10)
AB = 2 * NU
GB = AB + 5 * NA  # global block:
G_LMU, G_MTOT, G_LC12, G_LC21, G_K5, G_C5, G_SIGMA, G_FR, G_DRAG, G_KSPEED, G_ROLL_LIMIT = range(11)
NP = GB + 11

# time-series outputs written by the kernel, in this order
TIME_VARS: dict[str, tuple[str, str]] = {
    "steer": ("rad", "road-wheel steering angle delta"),
    "vx1": ("m/s", "tractor longitudinal speed"),
    "yaw_rate1": ("rad/s", "tractor yaw rate"),
    "yaw_rate2": ("rad/s", "semitrailer yaw rate"),
    "ay1": ("m/s^2", "tractor CoG lateral acceleration (planar, unit frame)"),
    "ay2": ("m/s^2", "semitrailer lateral acceleration at O2 (its zero-payload CoG), unit frame"),
    "articulation": ("rad", "articulation angle psi1 - psi2"),
    "x_front_axle": ("m", "tractor front-axle midpoint, ground x"),
    "y_front_axle": ("m", "tractor front-axle midpoint, ground y"),
    "x_rear_axle": ("m", "rearmost semitrailer-axle midpoint, ground x"),
    "y_rear_axle": ("m", "rearmost semitrailer-axle midpoint, ground y"),
    "vy1": ("m/s", "tractor lateral speed at O1 (tractor frame)"),
    "roll1": ("rad", "tractor sprung-mass roll angle (positive: leaning right)"),
    "roll2": ("rad", "semitrailer sprung-mass roll angle (positive: leaning right)"),
    "ltr1": ("1", "tractor lateral load-transfer ratio sum(Fz_right - Fz_left) / sum(Fz)"),
    "ltr2": ("1", "semitrailer lateral load-transfer ratio sum(Fz_right - Fz_left) / sum(Fz)"),
}
N_OUT = len(TIME_VARS)
ROLLED_OVER = 2  # failure code: |roll angle| beyond roll_limit
FAIL_REASONS = {NONFINITE: "non-finite state (integration diverged)",
                ROLLED_OVER: "rolled over: |roll angle| exceeded roll_limit"}


# ---------------------------------------------------------------------------------------------------
# compiled right-hand side
# ---------------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _mv(P, b, a0, a1, a2, a3):
    """(4,) product of the 4×4 inverse mass matrix stored at P[b:b+16] with (a0, a1, a2, a3)."""
    return (P[b] * a0 + P[b + 1] * a1 + P[b + 2] * a2 + P[b + 3] * a3,
            P[b + 4] * a0 + P[b + 5] * a1 + P[b + 6] * a2 + P[b + 7] * a3,
            P[b + 8] * a0 + P[b + 9] * a1 + P[b + 10] * a2 + P[b + 11] * a3,
            P[b + 12] * a0 + P[b + 13] * a1 + P[b + 14] * a2 + P[b + 15] * a3)


N_WORK = 6 * 10   # scratch of the right-hand side: six per-wheel quantities for the ten wheel positions
W_ALPHA, W_FZT, W_KMAX, W_NSIDE, W_FZ, W_FY = (q * 10 for q in range(6))


@njit(cache=True, error_model="numpy")
def rhs_nb(x, delta, vref, P, tp, flags, dx, aux):
    """Time derivative ``dx`` of the state ``x`` at road-wheel angle ``delta`` [rad].

    ``P`` is one sample's parameter row, ``tp`` the packed tyre coefficients, ``flags`` the
    reduction switches (rigid_roll, linear_tyres, small_angle_slip). ``aux`` receives
    (ay1, ay2, ltr1, ltr2, wheel_lift) at this state. (Allocates its scratch; the batched
    integrator calls :func:`rhs_work_nb` with a scratch it reuses.)
    """
    rhs_work_nb(x, delta, vref, P, tp, flags, dx, aux, np.empty(N_WORK))


@njit(cache=True, fastmath=True, error_model="numpy")
def rhs_work_nb(x, delta, vref, P, tp, flags, dx, aux, work):
    """:func:`rhs_nb` with a caller-owned scratch ``work`` (N_WORK,).

    Three passes over the wheels: slips and loads per axle; then the ten Magic-Formula forces in
    one tight loop over independent wheels (so the processor overlaps them instead of waiting out
    each evaluation's chain of divisions and arctangents); then the axle forces and moments.
    Nothing is allocated.
    """
    rigid = flags[0] != 0
    linear = flags[1] != 0
    small = flags[2] != 0
    th = x[ITH]
    u1 = x[IU1]
    v1 = x[IV1]
    r1 = x[IR1]
    r2 = x[IR2]
    ph1 = x[IPH1]
    ph2 = x[IPH2]
    dph1 = x[IDPH1]
    dph2 = x[IDPH2]
    lc12 = P[GB + G_LC12]
    lc21 = P[GB + G_LC21]
    d1 = P[UB + U_D]
    d2 = P[UB + NU + U_D]
    ct = cos_nb(th)
    st = sin_nb(th)
    # hitch velocity in the tractor frame, then in the semitrailer frame: w2 = R(theta) w1
    w1x = u1
    w1y = v1 - lc12 * r1 - d1 * dph1
    w2x = ct * w1x - st * w1y
    w2y = st * w1x + ct * w1y
    u2 = w2x
    v2 = w2y - lc21 * r2 + d2 * dph2

    cd = cos_nb(delta)
    sd = sin_nb(delta)
    lmu = P[GB + G_LMU]
    # tyre coefficients as scalars (the compiler then shares reciprocals across the ten tyres)
    inv_fz0 = 1.0 / tp[FZ0]
    pcy1 = tp[PCY1]
    pdy1 = tp[PDY1]
    pdy2 = tp[PDY2]
    pey1 = tp[PEY1]
    pey2 = tp[PEY2]
    ky_fz0 = tp[PKY1] * tp[FZ0]
    inv_fz_ky = 1.0 / (tp[PKY2] * tp[FZ0])
    mu_cap = lmu * pdy1
    sigma = P[GB + G_SIGMA]
    fr = P[GB + G_FR]
    fdrive = P[GB + G_KSPEED] * P[GB + G_MTOT] * (vref - u1)
    fx1 = 0.0
    fy1 = 0.0
    mz1 = 0.0
    fx2 = 0.0
    fy2 = 0.0
    mz2 = 0.0
    dfz1 = 0.0
    dfz2 = 0.0
    lift = 0.0
    # pass 1: slips (lagged), lateral load transfer and wheel loads per axle
    for j in range(5):
        a = AB + j * NA
        if j < 2:
            u, v, r, ph, dph = u1, v1, r1, ph1, dph1
        else:
            u, v, r, ph, dph = u2, v2, r2, ph2, dph2
        xj = P[a + A_X]
        yh = P[a + A_HALF]
        n_side = P[a + A_N]
        ky_tyre = P[a + A_KY]
        fz_axle = P[a + A_FZ]
        vw = v + xj * r
        uwl = u - yh * r
        uwr = u + yh * r
        # Magic-Formula lateral slip (Pacejka 2012, Eq. 4.E3): tan(alpha) = -V_cy / |V_cx| in the
        # wheel frame, i.e. tan(delta - atan(vw/uw)) on the steer axle and -vw/uw elsewhere
        if small:
            sl_l = (delta if j == 0 else 0.0) - vw / uwl
            sl_r = (delta if j == 0 else 0.0) - vw / uwr
        elif j == 0:
            sl_l = (uwl * sd - vw * cd) / max(abs(uwl * cd + vw * sd), VX_MIN)
            sl_r = (uwr * sd - vw * cd) / max(abs(uwr * cd + vw * sd), VX_MIN)
        else:
            sl_l = -vw / max(abs(uwl), VX_MIN)
            sl_r = -vw / max(abs(uwr), VX_MIN)
        kl = ISLIP + 2 * j
        if sigma > 0.0:
            dx[kl] = abs(uwl) / sigma * (sl_l - x[kl])
            dx[kl + 1] = abs(uwr) / sigma * (sl_r - x[kl + 1])
            al = x[kl]
            ar = x[kl + 1]
        else:
            dx[kl] = 0.0
            dx[kl + 1] = 0.0
            al = sl_l
            ar = sl_r
        # lateral load transfer: roll-centre part from the linearised axle force (removes the
        # algebraic loop Fy <-> Fz), suspension part from the roll angle and rate
        fy_lin = n_side * ky_tyre * (al + ar)
        cap = mu_cap * fz_axle
        fy_lin = min(max(fy_lin, -cap), cap)
        dfz = P[a + A_HRC] * fy_lin
        if not rigid:
            dfz += P[a + A_K] * ph + P[a + A_C] * dph
        dfz /= 2.0 * yh
        half_load = 0.5 * fz_axle
        if dfz >= half_load:
            dfz = half_load
            lift = 1.0
        elif dfz <= -half_load:
            dfz = -half_load
            lift = 1.0
        fzl = half_load - dfz
        fzr = half_load + dfz
        wl = 2 * j
        work[W_ALPHA + wl] = al
        work[W_ALPHA + wl + 1] = ar
        inv_n = 1.0 if n_side == 1.0 else 0.5
        work[W_FZT + wl] = fzl * inv_n
        work[W_FZT + wl + 1] = fzr * inv_n
        work[W_KMAX + wl] = ky_fz0 * P[a + A_LKY]
        work[W_KMAX + wl + 1] = ky_fz0 * P[a + A_LKY]
        work[W_NSIDE + wl] = n_side
        work[W_NSIDE + wl + 1] = n_side
        work[W_FZ + wl] = fzl
        work[W_FZ + wl + 1] = fzr
        if j < 2:
            dfz1 += 2.0 * dfz
        else:
            dfz2 += 2.0 * dfz
    # pass 2: the lateral force of every wheel position (independent of each other)
    if linear:
        for w in range(10):
            work[W_FY + w] = work[W_NSIDE + w] * P[AB + (w // 2) * NA + A_KY] * work[W_ALPHA + w]
    else:
        for w in range(10):
            work[W_FY + w] = work[W_NSIDE + w] * mf_force_nb(
                work[W_ALPHA + w], work[W_FZT + w], inv_fz0, pcy1, pdy1, pdy2, pey1, pey2,
                work[W_KMAX + w], inv_fz_ky, lmu)
    # pass 3: axle forces and moments in the unit frames
    for j in range(5):
        a = AB + j * NA
        if j < 2:
            u, r = u1, r1
        else:
            u, r = u2, r2
        xj = P[a + A_X]
        yh = P[a + A_HALF]
        uwl = u - yh * r
        uwr = u + yh * r
        fzl = work[W_FZ + 2 * j]
        fzr = work[W_FZ + 2 * j + 1]
        fyl = work[W_FY + 2 * j]
        fyr = work[W_FY + 2 * j + 1]
        fxl = -fr * fzl if uwl >= 0.0 else fr * fzl
        fxr = -fr * fzr if uwr >= 0.0 else fr * fzr
        if j == 1:
            fxl += 0.5 * fdrive
            fxr += 0.5 * fdrive
        if j == 0:
            fxl, fyl = fxl * cd - fyl * sd, fxl * sd + fyl * cd
            fxr, fyr = fxr * cd - fyr * sd, fxr * sd + fyr * cd
        fxa = fxl + fxr
        fya = fyl + fyr
        mza = xj * fya - yh * (fxl - fxr)
        if j < 2:
            fx1 += fxa
            fy1 += fya
            mz1 += mza
        else:
            fx2 += fxa
            fy2 += fya
            mz2 += mza
    fx1 -= P[GB + G_DRAG] * u1 * abs(u1)

    # generalised forces Q (u, v, r, phi) per unit
    m5 = P[GB + G_K5] * (ph1 - ph2) + P[GB + G_C5] * (dph1 - dph2)
    b1 = UB
    b2 = UB + NU
    m, c, S = P[b1 + U_M], P[b1 + U_C], P[b1 + U_S]
    q10 = m * (v1 * r1 + c * r1 * r1) + fx1
    q11 = -m * u1 * r1 + fy1
    q12 = -m * c * u1 * r1 + mz1
    q13 = S * u1 * r1 + S * G * ph1 - P[b1 + U_KSUM] * ph1 - P[b1 + U_CSUM] * dph1 - m5
    m, c, S = P[b2 + U_M], P[b2 + U_C], P[b2 + U_S]
    q20 = m * (v2 * r2 + c * r2 * r2) + fx2
    q21 = -m * u2 * r2 + fy2
    q22 = -m * c * u2 * r2 + mz2
    q23 = S * u2 * r2 + S * G * ph2 - P[b2 + U_KSUM] * ph2 - P[b2 + U_CSUM] * dph2 + m5
    # hitch constraint A1 q1' - R(-theta) A2 q2' = b with the multiplier lam entering as
    # M1 q1' = Q1 + A1^T lam, M2 q2' = Q2 - A2^T R(theta) lam; Schur complement
    # H = K1 + R(-theta) K2 R(-theta)^T (K_i = A_i Minv_i A_i^T and E_i = Minv_i A_i^T per sample)
    thd = r1 - r2
    bx = -thd * (st * w2x - ct * w2y)
    by = -thd * (ct * w2x + st * w2y)
    z1 = _mv(P, b1, q10, q11, q12, q13)
    z2 = _mv(P, b2, q20, q21, q22, q23)
    a1x = z1[0]
    a1y = z1[1] - lc12 * z1[2] - d1 * z1[3]
    a2x = z2[0]
    a2y = z2[1] + lc21 * z2[2] - d2 * z2[3]
    e0 = bx - a1x + (ct * a2x + st * a2y)
    e1 = by - a1y + (-st * a2x + ct * a2y)
    k00 = P[b2 + U_K]
    k01 = P[b2 + U_K + 1]
    k11 = P[b2 + U_K + 2]
    h00 = P[b1 + U_K] + ct * ct * k00 + 2.0 * ct * st * k01 + st * st * k11
    h01 = P[b1 + U_K + 1] + (ct * ct - st * st) * k01 + ct * st * (k11 - k00)
    h11 = P[b1 + U_K + 2] + st * st * k00 - 2.0 * ct * st * k01 + ct * ct * k11
    det = h00 * h11 - h01 * h01
    lam0 = (h11 * e0 - h01 * e1) / det
    lam1 = (-h01 * e0 + h00 * e1) / det
    mu0 = ct * lam0 - st * lam1
    mu1 = st * lam0 + ct * lam1
    e = b1 + U_E
    du1 = z1[0] + P[e] * lam0 + P[e + 1] * lam1
    dv1 = z1[1] + P[e + 2] * lam0 + P[e + 3] * lam1
    dr1 = z1[2] + P[e + 4] * lam0 + P[e + 5] * lam1
    ddph1 = z1[3] + P[e + 6] * lam0 + P[e + 7] * lam1
    e = b2 + U_E
    dv2 = z2[1] - (P[e + 2] * mu0 + P[e + 3] * mu1)
    dr2 = z2[2] - (P[e + 4] * mu0 + P[e + 5] * mu1)
    ddph2 = z2[3] - (P[e + 6] * mu0 + P[e + 7] * mu1)

    psi = x[IPSI]
    dx[IX] = u1 * cos_nb(psi) - v1 * sin_nb(psi)
    dx[IY] = u1 * sin_nb(psi) + v1 * cos_nb(psi)
    dx[IPSI] = r1
    dx[ITH] = r1 - r2
    dx[IU1] = du1
    dx[IV1] = dv1
    dx[IR1] = dr1
    dx[IDPH1] = ddph1
    dx[IR2] = dr2
    dx[IDPH2] = ddph2
    dx[IPH1] = dph1
    dx[IPH2] = dph2
    aux[0] = dv1 + u1 * r1
    aux[1] = dv2 + u2 * r2
    aux[2] = dfz1 / (P[AB + A_FZ] + P[AB + NA + A_FZ])
    aux[3] = dfz2 / (P[AB + 2 * NA + A_FZ] + P[AB + 3 * NA + A_FZ] + P[AB + 4 * NA + A_FZ])
    aux[4] = lift


@njit(cache=True, error_model="numpy")
def _write(out, i, k, x, delta, aux, geo):
    """Store the outputs of sample ``i`` at grid point ``k``; ``geo`` = (l11, lc12, lc21, l23)."""
    psi1 = x[IPSI]
    psi2 = psi1 - x[ITH]
    c1 = cos_nb(psi1)
    s1 = sin_nb(psi1)
    c2 = cos_nb(psi2)
    s2 = sin_nb(psi2)
    hx = x[IX] - geo[1] * c1
    hy = x[IY] - geo[1] * s1
    out[0, i, k] = delta
    out[1, i, k] = x[IU1]
    out[2, i, k] = x[IR1]
    out[3, i, k] = x[IR2]
    out[4, i, k] = aux[0]
    out[5, i, k] = aux[1]
    out[6, i, k] = x[ITH]
    out[7, i, k] = x[IX] + geo[0] * c1
    out[8, i, k] = x[IY] + geo[0] * s1
    out[9, i, k] = hx - (geo[2] + geo[3]) * c2
    out[10, i, k] = hy - (geo[2] + geo[3]) * s2
    out[11, i, k] = x[IV1]
    out[12, i, k] = x[IPH1]
    out[13, i, k] = x[IPH2]
    out[14, i, k] = aux[2]
    out[15, i, k] = aux[3]


@njit(cache=True, error_model="numpy")
def _stage_rhs(x, j, dx, aux, p, steer, vref, tp, flags, work, out, i, geo, lift_step):
    """:func:`rhs_work_nb` at stage-grid index ``j`` for the RK4 driver (arguments after ``aux`` as
    in :func:`simulate_batch_nb`, for sample ``i``; ``work`` is its scratch)."""
    rhs_work_nb(x, steer[j], vref, p, tp, flags, dx, aux, work)


@njit(cache=True, error_model="numpy")
def _observe(k, x, aux, p, steer, vref, tp, flags, work, out, i, geo, lift_step):
    """Outputs at grid point ``k``, and the first grid point at which a wheel lifts."""
    _write(out, i, k, x, steer[2 * k], aux, geo)
    if aux[4] > 0.0 and lift_step[i] < 0:
        lift_step[i] = k


@njit(cache=True, error_model="numpy")
def _check(x, p, steer, vref, tp, flags, work, out, i, geo, lift_step):
    """Roll-over: |roll angle| of either unit beyond ``roll_limit``."""
    roll_limit = p[GB + G_ROLL_LIMIT]
    return ROLLED_OVER if abs(x[IPH1]) > roll_limit or abs(x[IPH2]) > roll_limit else 0


_rk4 = make_rk4(_stage_rhs, _observe, _check)


@njit(cache=True, error_model="numpy")
def _integrate_one(i, x0, p, steer_half, dt, vref, tp, flags, geo, out, lift_step):
    """RK4 for sample ``i`` from ``x0``; returns the failure code and the first grid point not
    reached. The state and scratch are allocated here, not in the ``prange`` body: numba hoists
    allocations out of a parallel loop and shares them between threads."""
    return _rk4(x0.copy(), dt, out.shape[2], np.empty(5), p, steer_half, vref, tp, flags, np.empty(N_WORK),
                out, i, geo, lift_step)


@njit(cache=True, parallel=True, error_model="numpy")
def simulate_batch_nb(P, x0, steer_half, dt, vref, tp, flags, geo, out, fail_code, fail_step, lift_step):
    """RK4 (:func:`bayesval.vehicles.integration.make_rk4`) over all samples (``prange``);
    ``steer_half`` holds delta on the stage grid t = 0, dt/2, dt, …; fail_code, fail_step and
    lift_step (n,) receive the failure flags and the first grid point with a lifted wheel (-1: none)."""
    for i in prange(P.shape[0]):
        ii = np.int64(i)  # prange indices are unsigned; mixing with signed ints would give floats
        code, step = _integrate_one(ii, x0[ii], P[ii], steer_half, dt, vref, tp, flags, geo, out, lift_step)
        if code != 0:
            fail_code[ii] = code
            fail_step[ii] = step
            out[:, ii, step:] = np.nan


# ---------------------------------------------------------------------------------------------------
# the model
# ---------------------------------------------------------------------------------------------------
class ReferenceModel:
    """Open reference tractor-semitrailer model (fulfils :class:`bayesval.vehicles.protocol.ReferenceModel`).

    Per-sample parameters (``uncertain``): ``payload_fraction`` p ∈ [0, 1] (0–24 t on the
    semitrailer), ``mu_road`` [-], ``payload_cog_height`` [m] and ``payload_position`` [m behind the
    king pin]; names not given take the value of ``params``.
    """

    uncertain: frozenset[str] = frozenset({"payload_fraction", "mu_road", "payload_cog_height",
                                           "payload_position"})

    def __init__(self, params: ReferenceParams | None = None) -> None:
        self.params = params or ReferenceParams()
        self._tp = self.params.tyre.packed()
        self._lky = self.params.ky_scales()
        p = self.params
        self._flags = np.array([p.rigid_roll, p.linear_tyres, p.small_angle_slip], dtype=np.int64)
        self._geo = np.array([p.l11, p.lc12, p.lc21, p.l23])

    # ---------------------------------------------------------------------------- sample handling
    def _check_samples(self, samples: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        if not isinstance(samples, dict) or not samples:
            raise ParameterError("samples", samples, f"need a dict with some of {sorted(self.uncertain)}")
        out: dict[str, np.ndarray] = {}
        n = None
        for name, values in samples.items():
            if name not in self.uncertain:
                raise ParameterError(name, values,
                                     f"unknown sample parameter; known: {sorted(self.uncertain)}", "samples")
            a = np.atleast_1d(np.asarray(values, dtype=float))
            if a.ndim != 1 or a.size == 0:
                raise ParameterError(name, values, "must be a non-empty 1-D array", "samples")
            if n is not None and a.size != n:
                raise ParameterError(name, a.size, f"length differs from the other samples ({n})", "samples")
            n = a.size
            bad = np.flatnonzero(~np.isfinite(a))
            if bad.size:
                raise ParameterError(f"{name}[{bad[0]}]", a[bad[0]], "must be finite", "samples")
            out[name] = a
        p = self.params
        limits = {"payload_fraction": (0.0, 1.0, "must lie in [0, 1]"),
                  "mu_road": (1e-3, math.inf, "must be > 0"),
                  "payload_cog_height": (1e-3, math.inf, "must be > 0 [m]"),
                  "payload_position": (0.0, p.lc21 + p.l22 - 1e-3,
                                       f"must lie in [0, {p.lc21 + p.l22}) m behind the king pin")}
        for name, a in out.items():
            lo, hi, why = limits[name]
            bad = np.flatnonzero((a < lo) | (a > hi))
            if bad.size:
                raise ParameterError(f"{name}[{bad[0]}]", float(a[bad[0]]), why, "samples")
        for name in self.uncertain:
            if name not in out:
                default = 0.0 if name == "payload_fraction" else getattr(p, name)
                out[name] = np.full(n, float(default))
        return out

    def sample_parameters(self, samples: dict[str, np.ndarray]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Per-sample parameter matrix (n, NP) for the compiled kernel, and per-sample outputs."""
        p = self.params
        s = self._check_samples(samples)
        n = s["payload_fraction"].size
        mp = s["payload_fraction"] * p.payload_max
        xp = p.lc21 - s["payload_position"]
        hp = s["payload_cog_height"]
        fz = p.static_axle_loads(s["payload_fraction"], s["payload_position"])    # (n, 5)
        P = np.zeros((n, NP))

        # tractor mass properties
        ms1 = p.m1 - p.m_unsprung11 - p.m_unsprung12
        xs1 = (p.m_unsprung12 * p.l12 - p.m_unsprung11 * p.l11) / ms1
        hra1 = p.h_rc11 + (p.h_rc12 - p.h_rc11) * (p.l11 - xs1) / (p.l11 + p.l12)
        hs1 = p.h_cg1 - hra1
        m_u = np.full(n, p.m1)
        c_u = np.zeros(n)
        I_u = np.full(n, p.Izz1)
        S_u = np.full(n, ms1 * hs1)
        Pxh_u = np.full(n, ms1 * xs1 * hs1)
        J_u = np.full(n, p.Ixx1 + ms1 * hs1 ** 2)
        units = [(m_u, c_u, I_u, S_u, Pxh_u, J_u, p.k_roll11 + p.k_roll12, p.c_roll11 + p.c_roll12,
                  p.h_fifth_wheel - hra1)]
        # semitrailer with payload (a uniform box of the given size)
        ms2 = p.m2 - 3 * p.m_unsprung2
        xs2 = p.m_unsprung2 * (p.l21 + p.l22 + p.l23) / ms2
        hra2 = p.h_rc2
        hs2 = p.h_cg2 - hra2
        hp2 = hp - hra2
        m_t = p.m2 + mp
        units.append((m_t, mp * xp / m_t,
                      p.Izz2 + mp * (p.payload_length ** 2 + p.payload_width ** 2) / 12 + mp * xp ** 2,
                      ms2 * hs2 + mp * hp2,
                      ms2 * xs2 * hs2 + mp * xp * hp2,
                      p.Ixx2 + ms2 * hs2 ** 2 + mp * (p.payload_width ** 2 + p.payload_height ** 2) / 12
                      + mp * hp2 ** 2,
                      3 * p.k_roll2, 3 * p.c_roll2, p.h_fifth_wheel - hra2))
        for i, (m, c, I, S, Pxh, J, ksum, csum, d) in enumerate(units):
            M = np.zeros((n, 4, 4))
            M[:, 0, 0] = m
            M[:, 1, 1] = m
            M[:, 1, 2] = M[:, 2, 1] = m * c
            M[:, 2, 2] = I
            M[:, 1, 3] = M[:, 3, 1] = -S
            M[:, 2, 3] = M[:, 3, 2] = -Pxh
            M[:, 3, 3] = J
            Minv = np.zeros((n, 4, 4))
            if p.rigid_roll:
                Minv[:, :3, :3] = np.linalg.inv(M[:, :3, :3])
            else:
                Minv[:] = np.linalg.inv(M)
            b = UB + i * NU
            P[:, b:b + 16] = Minv.reshape(n, 16)
            A = np.zeros((2, 4))              # hitch velocity = A (u, v, r, phi') in the unit frame
            A[0, 0] = 1.0
            A[1, 1] = 1.0
            A[1, 2] = -p.lc12 if i == 0 else p.lc21
            A[1, 3] = -d
            E = Minv @ A.T                    # (n, 4, 2)
            K = A @ E                         # (n, 2, 2)
            P[:, b + U_E:b + U_E + 8] = E.reshape(n, 8)
            P[:, b + U_K] = K[:, 0, 0]
            P[:, b + U_K + 1] = K[:, 0, 1]
            P[:, b + U_K + 2] = K[:, 1, 1]
            P[:, b + U_M] = m
            P[:, b + U_C] = c
            P[:, b + U_S] = S
            P[:, b + U_KSUM] = ksum
            P[:, b + U_CSUM] = csum
            P[:, b + U_D] = d

        # axles
        xs = (p.l11, -p.l12, -p.l21, -p.l22, -p.l23)
        tracks = (p.track11, p.track12, p.track2, p.track2, p.track2)
        ks = (p.k_roll11, p.k_roll12, p.k_roll2, p.k_roll2, p.k_roll2)
        cs = (p.c_roll11, p.c_roll12, p.c_roll2, p.c_roll2, p.c_roll2)
        hrc = (p.h_rc11, p.h_rc12, p.h_rc2, p.h_rc2, p.h_rc2)
        ccy = np.empty((n, 5))
        for j in range(5):
            a = AB + j * NA
            nside = p.TYRES_PER_SIDE[j]
            ky = cornering_stiffness(fz[:, j] / (2 * nside), p.tyre, lky=self._lky[j])
            P[:, a + A_FZ] = fz[:, j]
            P[:, a + A_KY] = ky
            P[:, a + A_LKY] = self._lky[j]
            P[:, a + A_X] = xs[j]
            P[:, a + A_HALF] = 0.5 * tracks[j]
            P[:, a + A_N] = nside
            P[:, a + A_K] = ks[j]
            P[:, a + A_C] = cs[j]
            P[:, a + A_HRC] = hrc[j]
            P[:, a + A_UNIT] = 0 if j < 2 else 1
            ccy[:, j] = 2 * nside * ky / fz[:, j]

        m_tot = p.m1 + p.m2 + mp
        P[:, GB + G_LMU] = s["mu_road"] / p.tyre.PDY1
        P[:, GB + G_MTOT] = m_tot
        P[:, GB + G_LC12] = p.lc12
        P[:, GB + G_LC21] = p.lc21
        P[:, GB + G_K5] = 0.0 if p.rigid_roll else p.k_roll_fifth
        P[:, GB + G_C5] = 0.0 if p.rigid_roll else p.c_roll_fifth
        P[:, GB + G_SIGMA] = p.relaxation_length
        P[:, GB + G_FR] = p.rolling_resistance
        P[:, GB + G_DRAG] = 0.5 * p.air_density * p.drag_area
        P[:, GB + G_KSPEED] = p.speed_gain
        P[:, GB + G_ROLL_LIMIT] = p.roll_limit

        fz0 = p.static_axle_loads(0.0)
        per_sample = {
            "m_add1": (fz[:, :2].sum(1) - fz0[:2].sum()) / G,
            "m_add2": (fz[:, 2:].sum(1) - fz0[2:].sum()) / G,
            "payload_mass": mp,
            "fz_fifth_wheel": p.fifth_wheel_load(s["payload_fraction"], s["payload_position"]),
            **{f"ccy_{a}": ccy[:, j] for j, a in enumerate(AXLES)},
            **{name: s[name] for name in sorted(self.uncertain)},
        }
        return P, per_sample

    def initial_state(self, P: np.ndarray, vref: float) -> np.ndarray:
        """Straight running at the P controller's equilibrium speed (drive force = resistances)."""
        n = P.shape[0]
        p = self.params
        w = P[:, GB + G_MTOT] * G
        kgain = P[:, GB + G_KSPEED] * P[:, GB + G_MTOT]
        u = np.full(n, float(vref))
        if p.speed_gain > 0:
            for _ in range(20):
                u = vref - (p.rolling_resistance * w + P[:, GB + G_DRAG] * u * u) / kgain
        x0 = np.zeros((n, N_STATE))
        x0[:, IU1] = u
        return x0

    # ---------------------------------------------------------------------------- simulation
    def simulate(self, samples: dict[str, np.ndarray], manoeuvre: Manoeuvre,
                 dt: float = DEFAULT_DT) -> xr.Dataset:
        """Simulate every sample of ``samples`` through ``manoeuvre`` on the grid of ``dt`` [s]."""
        t = manoeuvre.time_grid(dt)
        P, per_sample = self.sample_parameters(samples)
        n = P.shape[0]
        # the stage grid as linspace: integration.stage_times(t) differs from it in the last bit at some
        # midpoints, which would move the reference's numbers (and tiny d by up to ~1e-9 relative)
        steer_half = steer_on_stage_grid(manoeuvre, np.linspace(0.0, t[-1], 2 * (t.size - 1) + 1))
        x0 = self.initial_state(P, manoeuvre.speed)
        out = np.empty((N_OUT, n, t.size))
        fail_code = np.zeros(n, np.int64)
        fail_step = np.full(n, -1, np.int64)
        lift_step = np.full(n, -1, np.int64)
        simulate_batch_nb(P, x0, steer_half, float(dt), float(manoeuvre.speed), self._tp, self._flags,
                          self._geo, out, fail_code, fail_step, lift_step)
        fail_time = fail_step * float(dt)
        lift_time = np.where(lift_step >= 0, lift_step * float(dt), np.nan)
        data = {name: out[k] for k, name in enumerate(TIME_VARS)}
        after_failure = np.isnan(out[0])
        for j, a in enumerate(AXLES):
            data[f"fz_{a}"] = np.where(after_failure, np.nan, P[:, AB + j * NA + A_FZ][:, None])
        failed = fail_code != 0
        reasons = [f"{FAIL_REASONS[c]} at t = {ft:.2f} s" if c else ""
                   for c, ft in zip(fail_code, fail_time, strict=True)]
        ds = make_dataset(t, data, model="reference", extra_units=TIME_VARS, failed=failed,
                          failure_reason=reasons,
                          attrs={"manoeuvre": manoeuvre.name, "dt": float(dt),
                                 **{k: (int(v) if isinstance(v, bool) else v)
                                    for k, v in self.params.as_dict().items()}})
        units = {"m_add1": "kg", "m_add2": "kg", "payload_mass": "kg", "fz_fifth_wheel": "N",
                 "payload_fraction": "1", "mu_road": "1", "payload_cog_height": "m",
                 "payload_position": "m", **{f"ccy_{a}": "1/rad" for a in AXLES}}
        # one update: assigning variables one by one re-aligns the Dataset every time
        ds.update({name: ("sample", np.asarray(values, float), {"units": units[name]})
                   for name, values in per_sample.items()})
        ds.update({"wheel_lift_time": ("sample", lift_time, {
            "units": "s", "long_name": "first time a wheel lifted (load clamped at 0), NaN if never"})})
        return ds

    # ---------------------------------------------------------------------------- for solve_ivp
    def rhs_callable(self, sample: dict[str, float], manoeuvre: Manoeuvre):
        """Per-sample right-hand side ``f(t, x)`` and initial state, the same compiled physics as
        :meth:`simulate` (for adaptive reference integrations, e.g. ``scipy.integrate.solve_ivp``)."""
        P, _ = self.sample_parameters({k: np.atleast_1d(v) for k, v in sample.items()})
        row = np.ascontiguousarray(P[0])
        x0 = self.initial_state(P, manoeuvre.speed)[0]
        vref = float(manoeuvre.speed)
        tp, flags = self._tp, self._flags
        aux = np.empty(5)

        def f(t: float, x: np.ndarray) -> np.ndarray:
            dx = np.empty(N_STATE)
            rhs_nb(np.ascontiguousarray(x, dtype=float), float(manoeuvre.steer(np.array([t]))[0]),
                   vref, row, tp, flags, dx, aux)
            return dx

        return f, x0
