"""The abstract model: a nonlinear single-track tractor-semitrailer (thesis §3.2, Eqs. 3.1–3.19).

Degrees of freedom and state (per sample)
    X1, Y1 [m]   tractor CoG in the ground frame (x forward at t = 0, y to the left; origin at the
                 tractor CoG at t = 0),
    psi1 [rad]   tractor yaw angle,
    vy1 [m/s]    tractor CoG lateral velocity in the tractor frame,
    r1 [rad/s]   tractor yaw rate,
    phi [rad]    articulation angle psi1 − psi2 (kept nonlinear: sin/cos of phi throughout),
    r2 [rad/s]   semitrailer yaw rate.
The tractor longitudinal speed vx1(t) is a prescribed input; the tractor's longitudinal equation
(Eq. 3.10, first row) then only yields the driving force needed, and longitudinal tyre forces are
neglected as in the thesis (§3.2.1).

Equations
    Newton–Euler per unit (Eqs. 3.4–3.11) with the accelerations of Eq. 3.9; the fifth wheel is a
    rigid joint whose velocity/acceleration compatibility (Eqs. 3.16–3.18) gives the semitrailer
    velocity (vx2, vy2) from (vx1, vy1, r1, phi, r2). The two coupling-force components are
    eliminated with the semitrailer's translational equations, which leaves a symmetric 3×3 mass
    matrix for (dvy1/dt, dr1/dt, dr2/dt) that is solved per stage (Eq. 3.19: dx/dt = f(x, u)).

Tyres (Eqs. 3.12–3.15), sign convention
    F_y,ij = −Ccy,ij · F_z,ij · s_y,ij with the slips of Eqs. 3.14/3.15,
    s_y,11 = (vy1 + l11 r1)/vx1 − δ,  s_y,12 = (vy1 − l12 r1)/vx1,  s_y,2j = (vy2 − l2j r2)/vx2,
    so a positive road-wheel angle δ gives a positive (leftward) front force and a left turn. The
    front force acts in the wheel frame and is rotated by δ into the tractor frame (Eq. 3.6); its
    longitudinal component is carried by the (unmodelled) drive force. The output ``fy_11`` [N] is
    F_y,11 in the wheel frame.

Load-dependent cornering coefficients (an extension of the thesis's model)
    Ccy,ij(F_z,ij) = Ccy,ij · (1 + k_ij · (F_z,ij / F_z,ij,0 − 1)) per sample, with F_z,ij the axle's
    static normal load — the load at t = 0 of ``DriveInputs`` (the vehicle driving straight before the
    manoeuvre), else :func:`static_axle_loads` of the sample — and F_z,ij,0 :func:`static_axle_loads` of
    the base parameters (zero payload). The coefficient is constant in time; the force still scales
    with the instantaneous F_z,ij(t). All k = 0 (the default) leaves the coefficients untouched, bit for
    bit. A coefficient that would not be > 0 at a sample's load is a :class:`ParameterError` naming the
    k (:func:`bayesval.vehicles.params.load_scaled_coefficients`).

Axle loads and added masses (§4.2)
    With ``DriveInputs`` (from a reference run) the axle normal forces F_z(t) and the speed come from
    the reference and the unit masses become m_i + m_add,i; yaw inertias are unchanged, as in the
    thesis. §4.2 does not say where the added masses sit; by default (``added_mass_at="load-points"``)
    each is placed where its weight reaches the axles — m_add,1 (the king-pin share of the payload) at
    the fifth wheel, m_add,2 (the tridem share) at the tridem centroid — so the unit CoGs move rearward
    by e_i = m_add,i · d_i / (m_i + m_add,i) and the lever arms l_ij, l_c,ij are measured from the moved
    CoGs. Those two point masses carry the payload's weight *and* its lateral inertia force to the axles
    in the same proportions as the real payload (lever rule), which placing m_add,1 at the tractor CoG
    (``added_mass_at="cog"``, the literal reading) does not: there the steer axle would take ~70 % of a
    king-pin load that really loads it by ~15 %. Accelerations ``ay1``/``ay2`` are reported at the
    unladen CoGs (a_y + e_i · dr_i/dt), where the reference reports them. Without inputs the loads
    are static: the semitrailer rests on the king pin and on its
    tridem, which is statically indeterminate (§4.2), so the tridem is assumed to share its load
    equally (resultant at the mean axle position); the king-pin load then loads the tractor at the
    fifth wheel and the tractor's two axles follow from its equilibrium (:func:`static_axle_loads`).

Integration: fixed-step RK4 (:mod:`bayesval.vehicles.integration`), compiled with numba and run in
parallel over samples. A sample whose state becomes non-finite or whose articulation exceeds 90°
(jackknife, outside the model's validity) is flagged with its reason; the others complete.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Literal

import numpy as np
import xarray as xr
from numba import njit, prange

from bayesval.errors import ParameterError
from bayesval.manoeuvres import Manoeuvre
from bayesval.vehicles.inputs import DriveInputs
from bayesval.vehicles.integration import (
    NONFINITE,
    cubic_to_stage_grid,
    make_rk4,
    stage_slopes,
    stage_times,
    steer_on_stage_grid,
    to_stage_grid,
)
from bayesval.vehicles.outputs import AXLES, DEFAULT_DT, make_dataset
from bayesval.vehicles.params import CORNERING, LOAD_SENSITIVITY, AbstractParams, G, load_scaled_coefficients
from bayesval.vehicles.tyres import cos_nb, sin_nb

#: order of the parameter columns of :func:`_param_matrix` (the fields of AbstractParams).
PARAM_NAMES: tuple[str, ...] = tuple(f.name for f in fields(AbstractParams))
#: the columns the compiled kernel takes, in its order: every field but the load sensitivities, which
#: enter through the cornering coefficients (:func:`kernel_params`).
KERNEL_NAMES: tuple[str, ...] = tuple(n for n in PARAM_NAMES if n not in LOAD_SENSITIVITY)
#: names of the state vector entries, in kernel order.
STATE_NAMES: tuple[str, ...] = ("X1", "Y1", "psi1", "vy1", "r1", "phi", "r2")

_N_STATE = 7
# kernel output rows
_OUT = ("yaw_rate1", "yaw_rate2", "ay1", "ay2", "articulation",
        "x_front_axle", "y_front_axle", "x_rear_axle", "y_rear_axle", "fy_11")
#: the output series of :class:`KernelRun`, in its order (variables of :mod:`bayesval.vehicles.outputs`).
OUTPUTS: tuple[str, ...] = _OUT
JACKKNIFE = 2  # failure code: articulation beyond 90 deg
_FAIL_REASONS = {NONFINITE: "state became non-finite",
                 JACKKNIFE: "articulation angle exceeded 90 deg (jackknife)"}
# fast-math flags that keep IEEE NaN/inf semantics (no 'nnan'/'ninf'): the divergence check relies
# on non-finite values propagating through the right-hand side
_SAFE_FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}


# ---------------------------------------------------------------------------------------------
# right-hand side


@njit(cache=True, fastmath=_SAFE_FASTMATH, error_model="numpy")
def _rhs(y, delta, cd, u, du, fz, p, madd, dy):
    """Eq. 3.19 for one sample: writes dx/dt into ``dy`` and returns (ay1, ay2) [m/s²].

    y: state (STATE_NAMES); delta [rad] and cd = cos(delta); u = vx1 [m/s]; du = dvx1/dt [m/s²];
    fz: 5 axle loads [N]; p: parameters in KERNEL_NAMES order followed by the CoG shifts (e1, e2) [m]
    (:func:`kernel_params`); madd: (m_add1, m_add2) [kg].
    """
    psi1 = y[2]
    v1 = y[3]
    r1 = y[4]
    phi = y[5]
    r2 = y[6]
    m1 = p[0] + madd[0]
    m2 = p[1] + madd[1]
    e1 = p[16]  # distance of the reporting point (unladen CoG) ahead of the CoG [m]
    e2 = p[17]
    izz1 = p[2]
    izz2 = p[3]
    l11 = p[4]
    l12 = p[5]
    l21 = p[6]
    l22 = p[7]
    l23 = p[8]
    lc12 = p[9]
    lc21 = p[10]

    c = cos_nb(phi)
    s = sin_nb(phi)
    # fifth-wheel compatibility (Eq. 3.16): coupling-point velocity in the tractor frame is
    # (u, w); rotated into the semitrailer frame and moved to its CoG.
    w = v1 - lc12 * r1
    u2 = u * c - w * s
    v2 = u * s + w * c - lc21 * r2

    # linear tyres, Eqs. 3.12-3.15 (sign convention: see module docstring)
    inv_u = 1.0 / u
    inv_u2 = 1.0 / u2
    f11 = -p[11] * fz[0] * ((v1 + l11 * r1) * inv_u - delta)
    f12 = -p[12] * fz[1] * ((v1 - l12 * r1) * inv_u)
    f21 = -p[13] * fz[2] * ((v2 - l21 * r2) * inv_u2)
    f22 = -p[14] * fz[3] * ((v2 - l22 * r2) * inv_u2)
    f23 = -p[15] * fz[4] * ((v2 - l23 * r2) * inv_u2)
    sf2 = f21 + f22 + f23
    mf2 = f21 * l21 + f22 * l22 + f23 * l23

    # semitrailer CoG acceleration (Eq. 3.17/3.18) = linear part in (dv1, dr1, dr2) + (e_u, e_v)
    dphi = r1 - r2
    e_u = du * c - (u * s + w * c) * dphi
    e_v = du * s + (u * c - w * s) * dphi
    # lateral coupling force on the tractor (tractor frame), known part; the coupling force follows
    # from the semitrailer's translational equations (Eq. 3.11, rows 1-2).
    qc = m2 * (s * (e_u - r2 * v2) - c * (e_v + r2 * u2)) + c * sf2

    # symmetric mass matrix and right-hand side: tractor lateral, tractor yaw, semitrailer yaw
    a11 = m1 + m2
    a12 = -m2 * lc12
    a13 = -m2 * c * lc21
    a22 = izz1 + m2 * lc12 * lc12
    a23 = m2 * lc12 * c * lc21
    a33 = izz2 + m2 * lc21 * lc21
    b1 = f11 * cd + f12 - m1 * r1 * u + qc
    b2 = l11 * f11 * cd - l12 * f12 - lc12 * qc
    b3 = lc21 * m2 * (e_v + r2 * u2) - lc21 * sf2 - mf2

    # Cramer's rule on the symmetric 3x3 system
    c11 = a22 * a33 - a23 * a23
    c12 = a13 * a23 - a12 * a33
    c13 = a12 * a23 - a13 * a22
    c22 = a11 * a33 - a13 * a13
    c23 = a12 * a13 - a11 * a23
    c33 = a11 * a22 - a12 * a12
    det = a11 * c11 + a12 * c12 + a13 * c13
    inv_det = 1.0 / det
    dv1 = (c11 * b1 + c12 * b2 + c13 * b3) * inv_det
    dr1 = (c12 * b1 + c22 * b2 + c23 * b3) * inv_det
    dr2 = (c13 * b1 + c23 * b2 + c33 * b3) * inv_det

    cp = cos_nb(psi1)
    sp = sin_nb(psi1)
    dy[0] = u * cp - v1 * sp
    dy[1] = u * sp + v1 * cp
    dy[2] = r1
    dy[3] = dv1
    dy[4] = dr1
    dy[5] = dphi
    dy[6] = dr2
    dv2 = c * dv1 - lc12 * c * dr1 - lc21 * dr2 + e_v
    return dv1 + r1 * u + e1 * dr1, dv2 + r2 * u2 + e2 * dr2


@njit(cache=True, error_model="numpy")
def rhs_single(y: np.ndarray, delta: float, u: float, du: float, fz: np.ndarray, p: np.ndarray,
               madd: np.ndarray) -> np.ndarray:
    """Compiled Eq. 3.19 for one sample, returning dx/dt (7,) (a thin wrapper of the batched kernel's
    right-hand side, for per-sample integrators such as ``scipy.integrate.solve_ivp``)."""
    dy = np.empty(_N_STATE)
    _rhs(y, delta, np.cos(delta), u, du, fz, p, madd, dy)
    return dy


# ---------------------------------------------------------------------------------------------
# batched kernel


@njit(cache=True, error_model="numpy")
def _write_outputs(out, i, k, y, ay1, ay2, p):
    psi1 = y[2]
    psi2 = psi1 - y[5]
    out[0, i, k] = y[4]
    out[1, i, k] = y[6]
    out[2, i, k] = ay1
    out[3, i, k] = ay2
    out[4, i, k] = y[5]
    c1 = cos_nb(psi1)
    s1 = sin_nb(psi1)
    out[5, i, k] = y[0] + p[4] * c1
    out[6, i, k] = y[1] + p[4] * s1
    xc = y[0] - p[9] * c1
    yc = y[1] - p[9] * s1
    out[7, i, k] = xc - (p[10] + p[8]) * cos_nb(psi2)
    out[8, i, k] = yc - (p[10] + p[8]) * sin_nb(psi2)


@njit(cache=True, error_model="numpy")
def _stage_rhs(y, j, dy, aux, p, steer, cos_steer, vx, dvx, fz, ma, fzs, out, i):
    """Eq. 3.19 at stage-grid index ``j`` for the RK4 driver; ``aux`` receives (ay1, ay2) [m/s²].

    Arguments after ``aux`` as in :func:`_integrate`, for sample ``i``; inputs constant in time have
    one column; ``fzs`` (5,) is scratch for the axle loads.
    """
    jv = min(j, vx.shape[0] - 1)
    jz = min(j, fz.shape[1] - 1)
    fzs[0] = fz[0, jz]  # written out: measurably faster than a loop in this hot path
    fzs[1] = fz[1, jz]
    fzs[2] = fz[2, jz]
    fzs[3] = fz[3, jz]
    fzs[4] = fz[4, jz]
    aux[0], aux[1] = _rhs(y, steer[j], cos_steer[j], vx[jv], dvx[jv], fzs, p, ma, dy)


@njit(cache=True, error_model="numpy")
def _observe(k, y, aux, p, steer, cos_steer, vx, dvx, fz, ma, fzs, out, i):
    """Outputs at grid point ``k`` (stage-grid index 2k); the steer-axle force in the wheel frame is
    F_y,11 = −Ccy11 · F_z,11 · s_y,11 with s_y,11 = (vy1 + l11 r1)/vx1 − δ (Eqs. 3.12, 3.14)."""
    _write_outputs(out, i, k, y, aux[0], aux[1], p)
    j = 2 * k
    jv = min(j, vx.shape[0] - 1)
    jz = min(j, fz.shape[1] - 1)
    out[9, i, k] = -p[11] * fz[0, jz] * ((y[3] + p[4] * y[4]) / vx[jv] - steer[j])


@njit(cache=True, error_model="numpy")
def _check(y, p, steer, cos_steer, vx, dvx, fz, ma, fzs, out, i):
    """Jackknife: |articulation| beyond 90 deg leaves the model's validity."""
    return JACKKNIFE if abs(y[5]) > 0.5 * np.pi else 0


_rk4 = make_rk4(_stage_rhs, _observe, _check)


@njit(cache=True, error_model="numpy")
def _integrate_one(i, p, steer, cos_steer, vx, dvx, fz, ma, h, out):
    """RK4 for sample ``i`` from rest (vx, dvx (M|1,), fz (5, M|1) of this sample); returns the
    failure code and the first grid point not reached. The state and scratch are allocated here,
    not in the ``prange`` body, out of which numba hoists allocations to reuse them across
    iterations (its parallel diagnostics list them)."""
    return _rk4(np.zeros(_N_STATE), h, out.shape[2], np.empty(2), p, steer, cos_steer, vx, dvx, fz, ma,
                np.empty(5), out, i)


@njit(cache=True, parallel=True, error_model="numpy")
def _integrate(params, steer, cos_steer, vx, dvx, fz, madd, h, out, fail_code, fail_step):
    """RK4 (:func:`bayesval.vehicles.integration.make_rk4`) over samples in parallel.

    params (n|1, 18) from :func:`kernel_params`; steer, cos_steer (n|1, M): δ and cos δ on the stage
    grid (M = 2N + 1), one row for all samples or one per sample;
    vx, dvx (n|1, M|1); fz (n|1, 5, M|1) (one column: constant in time); madd (n|1, 2);
    out (10, n, N + 1) is filled; fail_code/fail_step (n,) receive the failure flags.
    """
    n = out.shape[1]
    for i in prange(n):
        ii = np.int64(i)  # prange indices are unsigned; mixing with signed ints would give floats
        js = min(ii, steer.shape[0] - 1)
        code, step = _integrate_one(ii, params[min(ii, params.shape[0] - 1)], steer[js], cos_steer[js],
                                    vx[min(ii, vx.shape[0] - 1)], dvx[min(ii, dvx.shape[0] - 1)],
                                    fz[min(ii, fz.shape[0] - 1)], madd[min(ii, madd.shape[0] - 1)], h, out)
        if code != 0:
            fail_code[ii] = code
            fail_step[ii] = step
            out[:, ii, step:] = np.nan


# ---------------------------------------------------------------------------------------------
# public API


def static_axle_loads(params: AbstractParams, *, per_sample: dict[str, np.ndarray] | None = None,
                      m_add: np.ndarray | None = None) -> np.ndarray:
    """Static axle normal forces [N], shape (n, 5) in ``AXLES`` order (n = 1 without per-sample values).

    Semitrailer: king-pin load F_k and tridem load with equal sharing (the semitrailer is statically
    indeterminate, §4.2), i.e. the tridem resultant at l̄ = (l21 + l22 + l23)/3 behind the CoG:
    F_k = m2 g l̄/(lc21 + l̄), F_2j = m2 g lc21/(3 (lc21 + l̄)). Tractor: vertical and pitch equilibrium
    with F_k acting at the fifth wheel, F_11 = (m1 g l12 + F_k (l12 − lc12))/(l11 + l12),
    F_12 = m1 g + F_k − F_11. Masses include ``m_add`` (n, 2) [kg] if given. The loads sum to (m1 + m2) g.
    """
    cols = _param_matrix(params, per_sample, None)
    get = {name: cols[:, j] for j, name in enumerate(PARAM_NAMES)}
    m1, m2 = get["m1"], get["m2"]
    if m_add is not None:
        m1 = m1 + m_add[:, 0]
        m2 = m2 + m_add[:, 1]
    lbar = (get["l21"] + get["l22"] + get["l23"]) / 3.0
    fk = m2 * G * lbar / (get["lc21"] + lbar)
    f2j = m2 * G * get["lc21"] / (3.0 * (get["lc21"] + lbar))
    f11 = (m1 * G * get["l12"] + fk * (get["l12"] - get["lc12"])) / (get["l11"] + get["l12"])
    f12 = m1 * G + fk - f11
    n = max(np.size(m1), np.size(f2j))
    return np.stack([np.broadcast_to(a, (n,)) for a in (f11, f12, f2j, f2j, f2j)], axis=1)


def _param_matrix(params: AbstractParams, per_sample: dict[str, np.ndarray] | None,
                  n: int | None) -> np.ndarray:
    """(n|1, len(PARAM_NAMES)) parameter columns; ``per_sample`` values are validated (finite, length n,
    and > 0 but for the load sensitivities k, which may have either sign)."""
    base = np.array([getattr(params, name) for name in PARAM_NAMES], dtype=float)
    if not per_sample:
        return base[None, :]
    lengths = {np.size(v) for v in per_sample.values()}
    n_ps = lengths.pop() if len(lengths) == 1 else None
    if n_ps is None or (n is not None and n_ps != n):
        raise ParameterError("per_sample", {k: np.shape(v) for k, v in per_sample.items()},
                             f"all per-sample arrays need the same length (number of samples {n})",
                             "per_sample")
    cols = np.repeat(base[None, :], n_ps, axis=0)
    for name, values in per_sample.items():
        if name not in PARAM_NAMES:
            raise ParameterError(name, "per-sample values", f"unknown parameter; known: {list(PARAM_NAMES)}",
                                 "per_sample")
        v = np.asarray(values, dtype=float).reshape(-1)
        signed = name in LOAD_SENSITIVITY
        bad = np.flatnonzero(~np.isfinite(v) if signed else ~np.isfinite(v) | (v <= 0))
        if bad.size:
            raise ParameterError(f"{name}[{bad[0]}]", float(v[bad[0]]),
                                 "must be a finite number" + ("" if signed else " > 0"), "per_sample")
        cols[:, PARAM_NAMES.index(name)] = v
    return cols


AddedMassPlacement = Literal["load-points", "cog"]


def kernel_params(cols: np.ndarray, madd: np.ndarray, added_mass_at: AddedMassPlacement = "load-points",
                  fz_static: np.ndarray | None = None, fz0: np.ndarray | None = None) -> np.ndarray:
    """Kernel parameter rows (n, 18): the ``KERNEL_NAMES`` columns of ``cols`` (n|1, len(PARAM_NAMES))
    with the lever arms measured from the CoGs moved by the added masses (module docstring, §4.2),
    followed by the CoG shifts e1, e2 [m].

    ``"load-points"``: m_add,1 at the fifth wheel (d_1 = lc12), m_add,2 at the tridem centroid
    (d_2 = (l21 + l22 + l23)/3), e_i = m_add,i d_i / (m_i + m_add,i); ``"cog"``: e_i = 0.
    Where a load sensitivity k is not 0 the cornering coefficients are those at the static loads
    ``fz_static`` (n|1, 5) relative to the zero-payload loads ``fz0`` (1, 5) [N]
    (:func:`bayesval.vehicles.params.load_scaled_coefficients`); with all k = 0 they are ``cols``'s.
    """
    if added_mass_at not in ("load-points", "cog"):
        raise ParameterError("added_mass_at", added_mass_at, "must be 'load-points' or 'cog'", "argument")
    n = max(cols.shape[0], madd.shape[0], 1 if fz_static is None else fz_static.shape[0])
    full = np.broadcast_to(cols, (n, cols.shape[1]))
    ix_all = {name: j for j, name in enumerate(PARAM_NAMES)}
    k = np.array(full[:, [ix_all[name] for name in KERNEL_NAMES]], dtype=float)
    ix = {name: j for j, name in enumerate(KERNEL_NAMES)}
    sens = full[:, [ix_all[name] for name in LOAD_SENSITIVITY]]
    if np.any(sens != 0.0):
        if fz_static is None or fz0 is None:
            raise ParameterError("k", "load sensitivities", "need the static and zero-payload axle loads",
                                 "argument")
        c = [ix[name] for name in CORNERING]
        k[:, c] = load_scaled_coefficients(k[:, c], sens, fz_static, fz0)
    ma = np.broadcast_to(np.asarray(madd, dtype=float), (n, 2))
    e = np.zeros((n, 2))
    if added_mass_at == "load-points":
        lbar = (k[:, ix["l21"]] + k[:, ix["l22"]] + k[:, ix["l23"]]) / 3.0
        e[:, 0] = ma[:, 0] * k[:, ix["lc12"]] / (k[:, ix["m1"]] + ma[:, 0])
        e[:, 1] = ma[:, 1] * lbar / (k[:, ix["m2"]] + ma[:, 1])
        k[:, ix["l11"]] += e[:, 0]
        k[:, ix["l12"]] -= e[:, 0]
        k[:, ix["lc12"]] -= e[:, 0]
        for name in ("l21", "l22", "l23"):
            k[:, ix[name]] -= e[:, 1]
        k[:, ix["lc21"]] += e[:, 1]
    return np.ascontiguousarray(np.hstack([k, e]))


def _sample_count(inputs: DriveInputs | None, n_samples: int | None,
                  per_sample: dict[str, np.ndarray] | None) -> int:
    candidates = {}
    if inputs is not None:
        candidates["inputs"] = inputs.n_samples
    if n_samples is not None:
        if int(n_samples) != n_samples or n_samples < 1:
            raise ParameterError("n_samples", n_samples, "must be an integer >= 1", "argument")
        candidates["n_samples"] = int(n_samples)
    if per_sample:
        candidates["per_sample"] = np.size(next(iter(per_sample.values())))
    if len(set(candidates.values())) > 1:
        raise ParameterError("n_samples", candidates, "inconsistent numbers of samples", "argument")
    return next(iter(candidates.values()), 1)


def _check_inputs(inputs: DriveInputs, t: np.ndarray) -> None:
    """Validate a reference run's inputs against the time grid, before any integration."""
    n = inputs.n_samples
    if inputs.t.shape != t.shape or not np.allclose(inputs.t, t, rtol=0, atol=1e-9):
        raise ParameterError("inputs.t", f"{inputs.t.size} points", f"must equal the simulation grid "
                             f"({t.size} points, dt = {t[1] - t[0]:g} s)", "inputs")
    checked = [("vx", inputs.vx, (n, t.size)), ("fz", inputs.fz, (n, 5, t.size)),
               ("m_add", inputs.m_add, (n, 2))]
    if inputs.steer is not None:
        checked.append(("steer", inputs.steer, (n, t.size)))
    for name, arr, shape in checked:
        if np.shape(arr) != shape:
            raise ParameterError(f"inputs.{name}", np.shape(arr), f"expected shape {shape}", "inputs")
        if np.isfinite(arr).all():  # the common case, without building the index list
            continue
        bad = np.argwhere(~np.isfinite(arr))
        if bad.size:
            idx = tuple(int(b) for b in bad[0])
            raise ParameterError(f"inputs.{name}{list(idx)}", float(arr[idx]), "must be finite", "inputs")
    bad = np.argwhere(inputs.vx <= 0) if (inputs.vx <= 0).any() else ()
    if len(bad):
        i, k = bad[0]
        raise ParameterError(f"inputs.vx[{i}, {k}]", float(inputs.vx[i, k]),
                             "speed must be > 0 (the slips of Eqs. 3.14/3.15 divide by it)", "inputs")
    bad = np.argwhere(inputs.fz < 0) if (inputs.fz < 0).any() else ()
    if len(bad):
        i, a, k = bad[0]
        raise ParameterError(f"inputs.fz_{AXLES[a]}[{i}, {k}]", float(inputs.fz[i, a, k]),
                             "axle load must be >= 0", "inputs")


def _check_masses(params: np.ndarray, m_add: np.ndarray) -> None:
    """Unit masses with the added masses must be > 0; ``params`` (n|1, ...) columns, ``m_add`` (n|1, 2)."""
    masses = params[:, :2] + m_add
    bad = np.argwhere(masses <= 0)
    if bad.size:
        i, u = bad[0]
        raise ParameterError(f"m{u + 1} + m_add{u + 1}[{i}]", float(masses[i, u]), "must be > 0", "inputs")


@dataclass(frozen=True)
class StagedInputs:
    """A reference run's inputs (:class:`DriveInputs`), checked and put on the RK4 stage grid once, for
    many runs of the abstract model with other parameters (:func:`stage_inputs`, :meth:`repeat`).

    ``vx``, ``dvx`` (n, 2N + 1) [m/s, m/s²]; ``fz`` (n, 5, 2N + 1 | 1) [N] (one column: constant in
    time); ``m_add`` (n, 2) [kg]; ``steer`` (n, 2N + 1) [rad] the reference's per-sample steer of a
    closed-loop manoeuvre (grid values as given, midpoints by :func:`cubic_to_stage_grid`) or
    ``None``; ``t`` the output grid and ``raw`` the inputs as given."""

    t: np.ndarray
    vx: np.ndarray
    dvx: np.ndarray
    fz: np.ndarray
    m_add: np.ndarray
    raw: DriveInputs
    steer: np.ndarray | None = None

    @property
    def n_samples(self) -> int:
        return self.vx.shape[0]

    def repeat(self, m: int) -> StagedInputs:
        """The inputs of all samples, ``m`` times over (sample ``w · n + j`` has the inputs of ``j``)."""
        def tile(a: np.ndarray) -> np.ndarray:
            return np.ascontiguousarray(np.tile(a, (m,) + (1,) * (a.ndim - 1)))

        steer = None if self.steer is None else tile(self.steer)
        raw = DriveInputs(t=self.raw.t, vx=tile(self.raw.vx), fz=tile(self.raw.fz),
                          m_add=tile(self.raw.m_add), steer=None if steer is None else tile(self.raw.steer))
        return StagedInputs(t=self.t, vx=tile(self.vx), dvx=tile(self.dvx), fz=tile(self.fz),
                            m_add=tile(self.m_add), raw=raw, steer=steer)


def stage_inputs(inputs: DriveInputs, manoeuvre: Manoeuvre, dt: float = DEFAULT_DT) -> StagedInputs:
    """Check ``inputs`` against the manoeuvre's grid and interpolate them to the stage grid."""
    t = manoeuvre.time_grid(dt)
    _check_inputs(inputs, t)
    fz_in = np.asarray(inputs.fz, dtype=float)
    # loads constant in time (static loads of a reference) are passed as one column
    fz_stage = fz_in[:, :, :1] if np.all(fz_in == fz_in[:, :, :1]) else to_stage_grid(fz_in)
    return StagedInputs(t=t, vx=np.ascontiguousarray(to_stage_grid(inputs.vx)),
                        dvx=np.ascontiguousarray(stage_slopes(inputs.vx, dt)),
                        fz=np.ascontiguousarray(fz_stage),
                        m_add=np.ascontiguousarray(inputs.m_add, dtype=float), raw=inputs,
                        steer=None if inputs.steer is None else
                        np.ascontiguousarray(cubic_to_stage_grid(inputs.steer)))


@dataclass(frozen=True)
class KernelRun:
    """The raw result of :func:`integrate_abstract`: ``series`` (len(OUTPUTS), n, N + 1) in
    :data:`OUTPUTS` order on the grid ``t`` [s] (NaN after a failure), ``fail_code``/``fail_step`` (n,)
    (0 / −1 where the sample completed), and what :func:`simulate_abstract` needs to build its Dataset."""

    t: np.ndarray
    series: np.ndarray
    fail_code: np.ndarray
    fail_step: np.ndarray
    steer: np.ndarray
    vx: np.ndarray
    fz: np.ndarray
    m_add: np.ndarray

    @property
    def failed(self) -> np.ndarray:
        return self.fail_code > 0


def integrate_abstract(params: AbstractParams, manoeuvre: Manoeuvre, *, dt: float = DEFAULT_DT,
                       inputs: DriveInputs | StagedInputs | None = None, n_samples: int | None = None,
                       per_sample: dict[str, np.ndarray] | None = None,
                       added_mass_at: AddedMassPlacement = "load-points") -> KernelRun:
    """:func:`simulate_abstract` without the Dataset: the output series as one array, for callers that
    run the model many times (calibration), which may pass :func:`stage_inputs` once instead of the
    ``DriveInputs``. Other arguments as :func:`simulate_abstract`."""
    t = manoeuvre.time_grid(dt)
    if isinstance(inputs, DriveInputs):
        inputs = stage_inputs(inputs, manoeuvre, dt)
    elif inputs is not None and (inputs.t.shape != t.shape
                                 or not np.allclose(inputs.t, t, rtol=0, atol=1e-9)):
        raise ParameterError("inputs.t", f"{inputs.t.size} points", f"must equal the simulation grid "
                             f"({t.size} points, dt = {dt:g} s)", "inputs")
    n = _sample_count(inputs, n_samples, per_sample)
    cols = _param_matrix(params, per_sample, n)
    if inputs is not None and inputs.steer is not None:
        steer_stage = inputs.steer    # the reference's driver's, per sample (closed loop)
    else:
        steer_stage = steer_on_stage_grid(manoeuvre, stage_times(t))[None, :]

    if inputs is None:
        vx_stage = np.full((1, 1), float(manoeuvre.speed))  # constant in time: one column
        dvx_stage = np.zeros((1, 1))
        madd = np.zeros((1, 2))
        loads = static_axle_loads(params, per_sample=per_sample)  # (n|1, 5)
        fz_stage = loads[:, :, None]
        fz_out = np.broadcast_to(fz_stage, (n, 5, t.size))
        vx_out = np.broadcast_to(vx_stage, (n, t.size))
    else:
        _check_masses(cols, inputs.m_add)
        vx_stage, dvx_stage, fz_stage, madd = inputs.vx, inputs.dvx, inputs.fz, inputs.m_add
        fz_out = np.asarray(inputs.raw.fz, dtype=float)
        vx_out = np.asarray(inputs.raw.vx, dtype=float)

    out = np.empty((len(_OUT), n, t.size))
    fail_code = np.zeros(n, dtype=np.int64)
    fail_step = np.full(n, -1, dtype=np.int64)
    # static loads for the load-dependent coefficients: at t = 0 (driving straight, before the manoeuvre)
    kparams = kernel_params(cols, madd, added_mass_at, fz_static=fz_stage[:, :, 0],
                            fz0=static_axle_loads(params))
    _integrate(kparams, steer_stage, np.ascontiguousarray(np.cos(steer_stage)),
               np.ascontiguousarray(vx_stage),
               np.ascontiguousarray(dvx_stage), np.ascontiguousarray(fz_stage),
               np.ascontiguousarray(madd), float(dt), out, fail_code, fail_step)

    # the moved CoG starts at the origin; translate so the unladen CoG does, as in the reference
    out[_OUT.index("x_front_axle")] -= kparams[:, 16:17]
    out[_OUT.index("x_rear_axle")] -= kparams[:, 16:17]
    return KernelRun(t=t, series=out, fail_code=fail_code, fail_step=fail_step, steer=steer_stage[:, 0::2],
                     vx=vx_out, fz=fz_out, m_add=madd)


def simulate_abstract(params: AbstractParams, manoeuvre: Manoeuvre, *, dt: float = DEFAULT_DT,
                      inputs: DriveInputs | None = None, n_samples: int | None = None,
                      per_sample: dict[str, np.ndarray] | None = None,
                      added_mass_at: AddedMassPlacement = "load-points") -> xr.Dataset:
    """Simulate the abstract model for a batch of samples (thesis §3.2; inputs as §4.2/§5.2.1).

    Parameters
    ----------
    params:     base parameters (Table 5.1 defaults).
    manoeuvre:  steering input δ(t) [rad]; without ``inputs`` also the constant speed [m/s].
    dt:         fixed RK4 step [s]; must divide the manoeuvre duration.
    inputs:     speed profile, axle loads and added masses per sample from a reference run; without
                it: constant speed ``manoeuvre.speed``, static axle loads, m_add = 0.
    n_samples:  number of samples when neither ``inputs`` nor ``per_sample`` fixes it.
    per_sample: per-sample values (n,) of any :class:`AbstractParams` field, e.g. ``{"Ccy11": ...}``.
    added_mass_at: where the added masses sit, ``"load-points"`` (default) or ``"cog"`` (module
                docstring).

    Returns
    -------
    Dataset (sample, time) in the schema of :func:`bayesval.vehicles.outputs.make_dataset` with
    ``failed``/``failure_reason`` per sample (time series NaN after a failure) and ``m_add1``,
    ``m_add2`` (sample) [kg].
    """
    run = integrate_abstract(params, manoeuvre, dt=dt, inputs=inputs, n_samples=n_samples,
                             per_sample=per_sample, added_mass_at=added_mass_at)
    t, out, fail_code, fail_step = run.t, run.series, run.fail_code, run.fail_step
    n, madd, vx_out, fz_out = out.shape[1], run.m_add, run.vx, run.fz
    failed = fail_code > 0
    reasons = [f"{_FAIL_REASONS[int(c)]} at t = {t[s]:.4g} s" if c else ""
               for c, s in zip(fail_code, fail_step, strict=True)]
    data: dict[str, np.ndarray] = {"steer": np.broadcast_to(run.steer, (n, t.size)), "vx1": vx_out}
    data.update({name: out[j] for j, name in enumerate(_OUT)})
    data.update({f"fz_{a}": fz_out[:, j, :] for j, a in enumerate(AXLES)})
    if failed.any():  # mark every series of a failed sample NaN from the failure on
        for name in ("vx1", *(f"fz_{a}" for a in AXLES)):
            data[name] = np.array(data[name], dtype=float)
            for i in np.flatnonzero(failed):
                data[name][i, fail_step[i]:] = np.nan
    ds = make_dataset(t, data, model="abstract", failed=failed, failure_reason=reasons,
                      attrs={"manoeuvre": manoeuvre.name, "dt": float(dt),
                             "axle_loads": "static" if inputs is None else "inputs"})
    m_add_full = np.broadcast_to(madd, (n, 2))
    ds.update({"m_add1": ("sample", np.array(m_add_full[:, 0]), {"units": "kg",
                                                                 "long_name": "added tractor mass"}),
               "m_add2": ("sample", np.array(m_add_full[:, 1]), {"units": "kg",
                                                                 "long_name": "added semitrailer mass"})})
    return ds


def make_rhs(params: AbstractParams, manoeuvre: Manoeuvre, *, fz: np.ndarray | None = None,
             m_add: tuple[float, float] = (0.0, 0.0),
             speed: Callable[[float], tuple[float, float]] | None = None,
             added_mass_at: AddedMassPlacement = "load-points",
             ) -> Callable[[float, np.ndarray], np.ndarray]:
    """The same right-hand side as :func:`simulate_abstract` for one sample, as ``f(t, x) -> dx/dt``.

    ``fz`` (5,) axle loads [N] (default: static; also the static loads of the load-dependent cornering
    coefficients), ``m_add`` [kg], ``speed(t) -> (vx1, dvx1/dt)``
    (default: the manoeuvre's constant speed). The initial state is ``np.zeros(7)``
    (:data:`STATE_NAMES`). Meant for per-sample integrators such as ``scipy.integrate.solve_ivp``.
    """
    ma = np.asarray(m_add, dtype=float)
    loads = static_axle_loads(params)[0] if fz is None else np.asarray(fz, dtype=float)
    p = kernel_params(np.array([[getattr(params, name) for name in PARAM_NAMES]], dtype=float),
                      ma[None, :], added_mass_at, fz_static=loads[None, :], fz0=static_axle_loads(params))[0]
    v0 = float(manoeuvre.speed)

    def f(t: float, x: np.ndarray) -> np.ndarray:
        u, du = (v0, 0.0) if speed is None else speed(t)
        return rhs_single(np.asarray(x, dtype=float), float(manoeuvre.steer(t)), u, du, loads, p, ma)

    return f


@njit(cache=True, error_model="numpy")
def advance_single(y: np.ndarray, h: float, n_t: int, p: np.ndarray, steer: np.ndarray, vx: np.ndarray,
                   dvx: np.ndarray, fz: np.ndarray, ma: np.ndarray, out: np.ndarray) -> tuple[int, int]:
    """Observe the state ``y`` (updated in place) at t_0 and advance it ``n_t − 1`` RK4 steps of ``h``
    [s], one sample (the exported FMU's step, :mod:`bayesval.vehicles.single_track_fmu`): ``steer``,
    ``vx``, ``dvx`` (2 n_t − 1,) and ``fz`` (5, 2 n_t − 1 | 1) on the stage grid, ``p`` a row of
    :func:`kernel_params`, ``ma`` (m_add1, m_add2) [kg]; ``out`` (len(OUTPUTS), 1, n_t) receives the
    outputs. Returns (failure code, first grid point not reached), (0, −1) when all were."""
    return _rk4(y, h, n_t, np.empty(2), p, steer, np.cos(steer), vx, dvx, fz, ma, np.empty(5), out,
                np.int64(0))
