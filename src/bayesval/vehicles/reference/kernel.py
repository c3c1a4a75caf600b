"""Compiled right-hand side and batched RK4 of the reference model (numba, parallel over samples).

The physics is described in :mod:`bayesval.vehicles.reference`; index names come from
:mod:`bayesval.vehicles.reference.layout`. The time loop is the shared one of
:func:`bayesval.vehicles.integration.make_rk4`.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from bayesval.vehicles.integration import make_rk4
from bayesval.vehicles.params import G
from bayesval.vehicles.reference.layout import (
    A_C,
    A_FZ,
    A_HALF,
    A_HRC,
    A_K,
    A_KY,
    A_LKY,
    A_N,
    A_X,
    AB,
    AUX_LIFT,
    AUX_LTR_DRIVE,
    AUX_LTR_STEER,
    AUX_LTR_TRIDEM,
    D_KI,
    D_KP,
    D_MAX_STEER,
    D_OFFSET,
    D_PREVIEW_MIN,
    D_PREVIEW_TIME,
    EV_SATURATED1,
    EV_SATURATED2,
    EV_WHEEL_LIFT,
    G_C5,
    G_DRAG,
    G_FR,
    G_K5,
    G_KSPEED,
    G_LC12,
    G_LC21,
    G_LMU,
    G_MTOT,
    G_ROLL_LIMIT,
    G_SIGMA,
    GB,
    I_STEER,
    IDPH1,
    IDPH2,
    IPH1,
    IPH2,
    IPSI,
    IR1,
    IR2,
    ISLIP,
    ITH,
    IU1,
    IV1,
    IX,
    IY,
    N_AUX,
    NA,
    NU,
    OUT_FY11,
    ROLLED_OVER,
    U_C,
    U_CSUM,
    U_D,
    U_E,
    U_K,
    U_KSUM,
    U_M,
    U_S,
    UB,
)
from bayesval.vehicles.reference.validity import SATURATION_SLOPE
from bayesval.vehicles.tyres import (
    FZ0,
    PCY1,
    PDY1,
    PDY2,
    PEY1,
    PEY2,
    PKY1,
    PKY2,
    cos_nb,
    mf_force_nb,
    saturated_nb,
    sin_nb,
)

VX_MIN = 0.1  # [m/s] floor of |V_cx| in the slip definition (the model is not for standstill)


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
    (ay1, ay2, Σ(Fz_right − Fz_left) [N] of the steer, drive and tridem axle groups, wheel_lift) at
    this state (layout ``AUX_*``).
    (Allocates its scratch; the batched integrator calls :func:`rhs_work_nb` with a scratch it
    reuses.)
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
    dfz_steer = 0.0   # sums of Fz_right - Fz_left per axle group
    dfz_drive = 0.0
    dfz_tridem = 0.0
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
        if j == 0:
            dfz_steer = 2.0 * dfz
        elif j == 1:
            dfz_drive = 2.0 * dfz
        else:
            dfz_tridem += 2.0 * dfz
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
    aux[AUX_LTR_STEER] = dfz_steer      # divided by the group's load only where it is observed
    aux[AUX_LTR_DRIVE] = dfz_drive
    aux[AUX_LTR_TRIDEM] = dfz_tridem
    aux[AUX_LIFT] = lift


@njit(cache=True, error_model="numpy")
def _write(out, i, k, x, delta, aux, p, geo):
    """Store the outputs of sample ``i`` at grid point ``k``; ``p`` its parameter row, ``geo`` =
    (l11, lc12, lc21, l23); the fifth wheel's position is the sample's (``p[GB + G_LC12]``), which a
    study may draw."""
    psi1 = x[IPSI]
    psi2 = psi1 - x[ITH]
    c1 = cos_nb(psi1)
    s1 = sin_nb(psi1)
    c2 = cos_nb(psi2)
    s2 = sin_nb(psi2)
    lc12 = p[GB + G_LC12]
    hx = x[IX] - lc12 * c1
    hy = x[IY] - lc12 * s1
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
    out[14, i, k] = aux[AUX_LTR_STEER] / p[AB + A_FZ]
    out[15, i, k] = aux[AUX_LTR_DRIVE] / p[AB + NA + A_FZ]
    out[16, i, k] = aux[AUX_LTR_TRIDEM] / (p[AB + 2 * NA + A_FZ] + p[AB + 3 * NA + A_FZ]
                                           + p[AB + 4 * NA + A_FZ])


@njit(cache=True, error_model="numpy")
def _stage_rhs(x, j, dx, aux, p, steer, vref, tp, flags, work, out, i, geo, events):
    """:func:`rhs_work_nb` at stage-grid index ``j`` for the RK4 driver (arguments after ``aux`` as
    in :func:`simulate_batch_nb`, for sample ``i``; ``work`` is its scratch)."""
    rhs_work_nb(x, steer[j], vref, p, tp, flags, dx, aux, work)


@njit(cache=True, error_model="numpy")
def _saturated(work, p, tp, w0, w1):
    """Every wheel position ``w0`` … ``w1 − 1`` saturated: (∂Fy/∂α)/Ky ≤ SATURATION_SLOPE at the
    slips and tyre loads in ``work`` (a lifted wheel counts; stops at the first one that is not)."""
    lmu = p[GB + G_LMU]
    for w in range(w0, w1):
        if not saturated_nb(work[W_ALPHA + w], work[W_FZT + w], tp, p[AB + (w // 2) * NA + A_LKY], lmu,
                            SATURATION_SLOPE):
            return False
    return True


@njit(cache=True, error_model="numpy")
def _observe(k, x, aux, p, steer, vref, tp, flags, work, out, i, geo, events):
    """Outputs at grid point ``k`` (``aux`` and ``work`` hold the right-hand side at this state), and
    the first grid points at which a wheel lifts and at which every tyre of a unit is saturated."""
    _write(out, i, k, x, steer[2 * k], aux, p, geo)
    _write_forces(out, i, k, work)
    _record_events(k, aux, p, tp, flags, work, i, events)


@njit(cache=True, error_model="numpy")
def _write_forces(out, i, k, work):
    """Tyre-force outputs at grid point ``k`` (``work`` holds the right-hand side there)."""
    out[OUT_FY11, i, k] = work[W_FY] + work[W_FY + 1]   # steer axle, wheel frame (before the rotation by δ)


@njit(cache=True, error_model="numpy")
def _record_events(k, aux, p, tp, flags, work, i, events):
    """The first grid points ``k`` at which a wheel lifts and at which every tyre of a unit is
    saturated (``aux`` and ``work`` hold the right-hand side at grid point ``k``)."""
    if aux[AUX_LIFT] > 0.0 and events[i, EV_WHEEL_LIFT] < 0:
        events[i, EV_WHEEL_LIFT] = k
    if flags[1] == 0:   # linear tyres never saturate
        if events[i, EV_SATURATED1] < 0 and _saturated(work, p, tp, 0, 4):
            events[i, EV_SATURATED1] = k
        if events[i, EV_SATURATED2] < 0 and _saturated(work, p, tp, 4, 10):
            events[i, EV_SATURATED2] = k


@njit(cache=True, error_model="numpy")
def _check(x, p, steer, vref, tp, flags, work, out, i, geo, events):
    """Roll-over: |roll angle| of either unit beyond ``roll_limit``."""
    roll_limit = p[GB + G_ROLL_LIMIT]
    return ROLLED_OVER if abs(x[IPH1]) > roll_limit or abs(x[IPH2]) > roll_limit else 0


_rk4 = make_rk4(_stage_rhs, _observe, _check)


@njit(cache=True, error_model="numpy")
def _integrate_one(i, x0, p, steer_half, dt, vref, tp, flags, geo, out, events):
    """RK4 for sample ``i`` from ``x0``; returns the failure code and the first grid point not
    reached. The state and scratch are allocated here, not in the ``prange`` body,
    out of which numba hoists allocations to reuse them across iterations (its parallel diagnostics
    list them)."""
    return _rk4(x0.copy(), dt, out.shape[2], np.empty(N_AUX), p, steer_half, vref, tp, flags,
                np.empty(N_WORK), out, i, geo, events)


@njit(cache=True, parallel=True, error_model="numpy")
def simulate_batch_nb(P, x0, steer_half, dt, vref, tp, flags, geo, out, fail_code, fail_step, events):
    """RK4 (:func:`bayesval.vehicles.integration.make_rk4`) over all samples (``prange``);
    ``steer_half`` holds delta on the stage grid t = 0, dt/2, dt, …; fail_code, fail_step (n,)
    receive the failure flags, ``events`` (n, N_EVENTS) the first grid points of the layout's
    ``EV_*`` events (-1: none; initialise it so); ``vref`` (n,) is each sample's target speed [m/s]."""
    for i in prange(P.shape[0]):
        ii = np.int64(i)  # prange indices are unsigned; mixing with signed ints would give floats
        code, step = _integrate_one(ii, x0[ii], P[ii], steer_half, dt, vref[ii], tp, flags, geo, out,
                                    events)
        if code != 0:
            fail_code[ii] = code
            fail_step[ii] = step
            out[:, ii, step:] = np.nan


# ------------------------------------------------------------------------------ closed-loop driver


@njit(cache=True, inline="always")
def _foot(path, j, tx, ty):
    """Squared distance from (tx, ty) to segment ``j`` of the driver's path and the position w of the
    foot along it (the first and last segments extend the path straight on)."""
    ax = path[0, j]
    ay = path[1, j]
    dx = path[0, j + 1] - ax
    dy = path[1, j + 1] - ay
    w = ((tx - ax) * dx + (ty - ay) * dy) / (dx * dx + dy * dy)
    if j > 0:
        w = max(w, 0.0)
    if j < path.shape[1] - 2:
        w = min(w, 1.0)
    fx = ax + w * dx - tx
    fy = ay + w * dy - ty
    return fx * fx + fy * fy, w


@njit(cache=True, error_model="numpy")
def course_error_nb(x, path, geo, work):
    """Course error a [rad] of the path-following driver at the state ``x`` and its feed-forward
    steer δ_ff [rad]: a is the angle from the direction of travel χ_T of the tracked point T to its
    aim direction θ + atan(e / l_p).

    T is the front-axle midpoint (l11 = ``geo[0]`` [m] ahead of O1) moved ``geo[D_OFFSET]`` [m] to the
    left; ``path`` (4, n) holds the path's vertices x, y, tangent angles θ and feed-forward steer;
    θ is the path's tangent angle at T's nearest path point, e [m] the distance of the path to the
    left of T and l_p = max(preview_min, preview_time · u1) [m] the preview distance: T aims at the
    path point l_p ahead of its nearest one, in the path frame (the single-point preview of
    MacAdam 1981, with the aim-point geometry of the Stanley controller, Hoffmann et al. 2007, under
    which a kinematic vehicle's T converges as ė = −(u1 / l_p) e). θ and δ_ff are interpolated
    linearly between the path's vertices. The nearest segment is found by descent from the one of the
    previous call, kept in ``work[N_WORK]`` (the path is sampled finely and does not come back near
    itself).
    """
    psi = x[IPSI]
    c = np.cos(psi)
    s = np.sin(psi)
    l11 = geo[0]
    off = geo[D_OFFSET]
    tx = x[IX] + l11 * c - off * s
    ty = x[IY] + l11 * s + off * c
    u = x[IU1]
    r = x[IR1]
    chi = psi + np.arctan2(x[IV1] + r * l11, u - r * off)
    n = path.shape[1]
    j = np.int64(work[N_WORK])
    d, w = _foot(path, j, tx, ty)
    while j + 2 < n:
        dn, wn = _foot(path, j + 1, tx, ty)
        if dn >= d:
            break
        j += 1
        d, w = dn, wn
    while j > 0:
        dn, wn = _foot(path, j - 1, tx, ty)
        if dn >= d:
            break
        j -= 1
        d, w = dn, wn
    work[N_WORK] = j
    dx = path[0, j + 1] - path[0, j]
    dy = path[1, j + 1] - path[1, j]
    fx = path[0, j] + w * dx - tx
    fy = path[1, j] + w * dy - ty
    e = (dx * fy - dy * fx) / np.sqrt(dx * dx + dy * dy)
    wc = min(max(w, 0.0), 1.0)
    theta = path[2, j] + wc * (path[2, j + 1] - path[2, j])
    ff = path[3, j] + wc * (path[3, j + 1] - path[3, j])
    lp = max(geo[D_PREVIEW_MIN], geo[D_PREVIEW_TIME] * abs(u))
    a = theta + np.arctan(e / lp) - chi
    return np.arctan2(np.sin(a), np.cos(a)), ff


@njit(cache=True, error_model="numpy")
def driver_nb(x, path, geo, work):
    """(δ [rad], dz/dt [rad/s]) of the path-following driver at the state ``x``: a PI law on the
    course error a (:func:`course_error_nb`), δ = kp · a + z with the integral part z = x[I_STEER],
    dz/dt = ki · a, δ limited to ±max_steer (z then held: no wind-up). In a steady state a = 0, i.e.
    T travels parallel to the path on its line: no offset on a straight line or a circle, whatever the
    tyres' slip."""
    a, ff = course_error_nb(x, path, geo, work)
    delta = ff + geo[D_KP] * a + x[I_STEER]
    rate = geo[D_KI] * a
    limit = geo[D_MAX_STEER]
    if delta > limit:
        delta = limit
        rate = min(rate, 0.0)
    elif delta < -limit:
        delta = -limit
        rate = max(rate, 0.0)
    return delta, rate


@njit(cache=True, error_model="numpy")
def _stage_rhs_cl(x, j, dx, aux, p, path, vref, tp, flags, work, out, i, geo, events):
    """:func:`_stage_rhs` of a closed-loop run: δ from the driver (:func:`driver_nb`)."""
    delta, rate = driver_nb(x, path, geo, work)
    rhs_work_nb(x, delta, vref, p, tp, flags, dx, aux, work)
    dx[I_STEER] = rate


@njit(cache=True, error_model="numpy")
def _observe_cl(k, x, aux, p, path, vref, tp, flags, work, out, i, geo, events):
    """:func:`_observe` of a closed-loop run: the steer output is the driver's."""
    delta, _ = driver_nb(x, path, geo, work)
    _write(out, i, k, x, delta, aux, p, geo)
    _write_forces(out, i, k, work)
    _record_events(k, aux, p, tp, flags, work, i, events)


_rk4_cl = make_rk4(_stage_rhs_cl, _observe_cl, _check)


@njit(cache=True, error_model="numpy")
def _integrate_one_cl(i, x0, p, path, dt, vref, tp, flags, geo, out, events):
    """:func:`_integrate_one` of a closed-loop run."""
    work = np.empty(N_WORK + 1)
    work[N_WORK] = 0.0   # the driver's nearest path segment
    return _rk4_cl(x0.copy(), dt, out.shape[2], np.empty(N_AUX), p, path, vref, tp, flags, work, out, i,
                   geo, events)


@njit(cache=True, parallel=True, error_model="numpy")
def simulate_closed_loop_nb(P, x0, path, dt, vref, tp, flags, geo, out, fail_code, fail_step, events):
    """:func:`simulate_batch_nb` with the path-following driver in the loop: ``x0`` (n, N_STATE_CL)
    carries the driver's integral steer after the vehicle's state, ``path`` (4, n_vertex) the target
    path (:func:`course_error_nb`), ``geo`` the geometry followed by the driver's parameters (layout
    ``D_*``); the steer each sample's driver produced is its ``steer`` output.

    ``path`` is two-dimensional where the open-loop steer is one-dimensional: the two RK4 drivers are
    closures of one function, and numba's on-disk cache tells their compiled code apart only by the
    argument types."""
    for i in prange(P.shape[0]):
        ii = np.int64(i)
        code, step = _integrate_one_cl(ii, x0[ii], P[ii], path, dt, vref[ii], tp, flags, geo, out,
                                       events)
        if code != 0:
            fail_code[ii] = code
            fail_step[ii] = step
            out[:, ii, step:] = np.nan
