"""Per-sample parameter rows of the reference model's kernel: mass properties of the laden units,
their inverse mass matrices and hitch-velocity Jacobians, axle blocks (static loads, calibrated
cornering stiffness, roll properties) and the global block (:mod:`bayesval.vehicles.reference.layout`).
"""

from __future__ import annotations

import numpy as np

from bayesval.vehicles.outputs import AXLES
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
    A_UNIT,
    A_X,
    AB,
    D_KI,
    D_KP,
    D_MAX_STEER,
    D_OFFSET,
    D_PREVIEW_MIN,
    D_PREVIEW_TIME,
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
    NA,
    NP,
    NU,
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
from bayesval.vehicles.reference_params import ReferenceParams
from bayesval.vehicles.tyres import cornering_stiffness


def parameter_rows(p: ReferenceParams, lky: np.ndarray, s: dict[str, np.ndarray]
                   ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Parameter matrix (n, NP) for the compiled kernel and per-sample outputs (added masses,
    payload mass, fifth-wheel load, axle cornering coefficients, the sample values).

    ``lky`` (5,): the axles' cornering-stiffness scales (:meth:`ReferenceParams.ky_scales`);
    ``s``: every uncertain parameter by name, (n,) each, already checked. The tyres' calibrated
    cornering-stiffness scales ``lky`` are multiplied by the sample's ``cornering_stiffness_scale``;
    the fifth wheel sits at the sample's ``lc12`` behind O1.
    """
    n = s["payload_fraction"].size
    mp = s["payload_fraction"] * p.payload_max
    xp = p.lc21 - s["payload_position"]
    hp = s["payload_cog_height"]
    lc12 = s["lc12"]
    fz = p.static_axle_loads(s["payload_fraction"], s["payload_position"], lc12)    # (n, 5)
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
        A = np.zeros((n, 2, 4))           # hitch velocity = A (u, v, r, phi') in the unit frame
        A[:, 0, 0] = 1.0
        A[:, 1, 1] = 1.0
        A[:, 1, 2] = -lc12 if i == 0 else p.lc21
        A[:, 1, 3] = -d
        E = Minv @ A.transpose(0, 2, 1)   # (n, 4, 2)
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
        scale = s["cornering_stiffness_scale"]     # Ky is linear in LKY (MF 5.2, Eq. 4.E25)
        ky = cornering_stiffness(fz[:, j] / (2 * nside), p.tyre, lky=lky[j]) * scale
        P[:, a + A_FZ] = fz[:, j]
        P[:, a + A_KY] = ky
        P[:, a + A_LKY] = lky[j] * scale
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
    P[:, GB + G_LC12] = lc12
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
        "fz_fifth_wheel": p.fifth_wheel_load(s["payload_fraction"], s["payload_position"], lc12),
        **{f"ccy_{a}": ccy[:, j] for j, a in enumerate(AXLES)},
        **{name: s[name] for name in sorted(s)},
    }
    return P, per_sample



def _preview_mean(x: np.ndarray, y: np.ndarray, values: np.ndarray, length: float) -> np.ndarray:
    """``values`` along the polyline (x, y) averaged over the arc length ``length`` [m] centred on each
    point (held at the end values beyond the path's ends)."""
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    if length <= 0 or s[-1] <= 0:
        return values
    area = np.concatenate([[0.0], np.cumsum(0.5 * (values[1:] + values[:-1]) * np.diff(s))])

    def integral(at: np.ndarray) -> np.ndarray:   # ∫_0^at values ds, the end values held beyond the ends
        inside = np.interp(np.clip(at, 0.0, s[-1]), s, area)
        return inside + np.minimum(at, 0.0) * values[0] + np.maximum(at - s[-1], 0.0) * values[-1]

    return (integral(s + 0.5 * length) - integral(s - 0.5 * length)) / length


def driver_inputs(params, manoeuvre) -> tuple[np.ndarray, np.ndarray]:
    """The ``path`` (4, n) and the driver's parameters (layout ``D_*``, after the geometry in ``geo``)
    of a closed-loop run of a :class:`bayesval.manoeuvres.PathFollowing` manoeuvre: the target path
    moved to the tracked point's start in the ground frame (the steer axle's midpoint at (l11, 0) from
    O1, or the wheel ``tracked_side`` · track11/2 to its left), its tangent angles and the feed-forward
    steer of its curvature κ: the kinematic (Ackermann) road-wheel angle δ_ff = sign(κ) atan(L1 / R_d)
    at which the tracked point runs on radius 1/|κ|, with L1 = l11 + l12 and
    R_d = √(1/κ² − L1²) + sign(κ) · offset the drive axle's radius (offset: the tracked point's
    distance left of the steer axle's midpoint). δ_ff is then averaged over the preview distance
    l_p = max(preview_min, preview_time · speed) centred on each path point: a step of curvature (where
    an arc starts or ends) becomes a steer ramp over l_p (about 1 s at 5 km/h), as a driver turns the
    wheel, instead of a step of several rad/s that no steering system makes and whose tyre-force
    transient would dominate the steer-tyre friction demand."""
    x, y, theta, kappa = (np.asarray(a, dtype=float) for a in manoeuvre.path())
    offset = manoeuvre.tracked_side * 0.5 * params.track11
    wheelbase = params.l11 + params.l12
    sign = np.sign(kappa)
    with np.errstate(divide="ignore"):
        radius = np.where(kappa != 0.0, 1.0 / np.abs(kappa), np.inf)
    drive_radius = np.sqrt(np.maximum(radius**2 - wheelbase**2, 0.0)) + sign * offset
    ff = _preview_mean(x, y, np.where(kappa != 0.0, sign * np.arctan2(wheelbase, drive_radius), 0.0),
                       max(manoeuvre.preview_min, manoeuvre.preview_time * float(manoeuvre.speed)))
    driver = np.zeros(D_MAX_STEER + 1 - D_PREVIEW_TIME)
    driver[np.array([D_PREVIEW_TIME, D_PREVIEW_MIN, D_KP, D_KI, D_OFFSET, D_MAX_STEER]) - D_PREVIEW_TIME] = (
        manoeuvre.preview_time, manoeuvre.preview_min, manoeuvre.kp, manoeuvre.ki, offset,
        manoeuvre.max_steer)
    return np.ascontiguousarray(np.stack([x + params.l11, y + offset, theta, ff])), driver
