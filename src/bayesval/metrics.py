"""Performance metrics of a simulated run (thesis §3.3), per sample, with stable keys.

Every metric is computed from a (sample, time) run Dataset in the schema of
:mod:`bayesval.vehicles.outputs`, vectorised over samples; a failed sample gives NaN.

Conventions
- Peaks are of |signal|, so a mirrored manoeuvre (δ → −δ) gives the same metrics.
- Final value M_f: the signal at the end of the manoeuvre's plateau (the window in which δ is held
  constant; for the 90° turn t2 = 12.5 s), or its last value when the manoeuvre has no plateau.
- Times (peak, settling) are measured from the steering onset t_on, the last grid time at which δ is
  still exactly 0 before it first departs from 0 (t0 = 2 s for the 90° turn).
- Rise time, overshoot and settling time work on the normalised response z = y/M_f, over
  [t_on, plateau end]; threshold crossings are located by linear interpolation between samples.

Keys (Table 5.4 order first, :data:`METRIC_KEYS`; extra keys :data:`EXTRA_KEYS` follow)
- ``peak_yaw_rate_tractor`` / ``_trailer`` [rad/s]: M_p = max |ψ̇_i|.
- ``peak_lat_acc_tractor`` / ``_trailer`` [m/s²]: M_p = max |a_yi| (CoG, unit frame).
- ``rearward_amplification`` [-]: RWA = max|a_y2| / max|a_y1| (Eq. 3.21).
- ``rise_time_lat_acc_tractor`` / ``_trailer`` [s]: t_r, from 10 % to 90 % of M_f (§3.3).
- ``peak_low_speed_offtracking`` [m]: the largest distance of the rearmost semitrailer-axle midpoint
  from the path traced by the tractor's front-axle midpoint; in a steady turn this is R_f − R_r
  (Eq. 3.22). The path is extended backwards along the initial vehicle axis (the vehicle drove
  straight before t = 0) so that the start of the run does not count as off-tracking.
- ``peak_time_<signal>`` [s]: t_p − t_on, time of max |y| (§3.3), refined between samples.
- ``overshoot_<signal>`` [%]: M_OV = (y_p − y_f)/y_f · 100 % (Eq. 3.20), y_p the peak before the
  plateau end in the direction of y_f.
- ``settling_time_<signal>`` [s]: time from t_on after which |y − M_f| ≤ 2 % |M_f| up to the plateau end.

Keys of the standard heavy-vehicle manoeuvres (:data:`STANDARD_KEYS`; definitions and clauses in
``docs/metrics.md``); where a run does not allow them (no free response, the fit band of a_y1 not
reached) they are NaN.
- ``rearward_amplification_yaw_rate`` [-]: max|ψ̇2| / max|ψ̇1| (ISO 14791, yaw-rate RWA).
- ``yaw_damping_ratio`` [-]: ζ from the log decrement of the articulation angle's free response after
  the steer input has ended (PBS yaw damping): successive extrema A_i of alternating sign give
  Λ = median ln|A_i / A_{i+1}| (half periods; the median keeps the first extremum, still shaped by
  the input, and a start where two modes mix from biasing it) and ζ = Λ / √(π² + Λ²).
- ``understeer_gradient_tractor`` [rad/(m/s²)]: d(δ − L1/R)/d a_y1 (ISO 14792 / ISO 4138), the
  least-squares slope over a_y1 in the manoeuvre's [ay_min, ay_max] with R = vx1/ψ̇1 and
  L1 the manoeuvre's ``wheelbase`` (:class:`bayesval.manoeuvres.SteadyCircle`).

Off-tracking keys of the PBS high-speed standards (:data:`PBS_HIGH_SPEED_KEYS`), from the paths of the steer
axle's midpoint (``x/y_front_axle``) and the rearmost axle's midpoint (``x/y_rear_axle``):
- ``high_speed_transient_offtracking`` [m]: in a lane change (:class:`bayesval.manoeuvres.LaneChange`),
  how far the rearmost axle tracks outside the steer axle's path (PBS: the lateral distance the last
  axle tracks outside the path of the steer axle): max_t s · (y_r(t) − Y_f(x_r(t))), Y_f(x) the steer
  axle's lateral position along its trace and s the sign of the lane change y_f(t_end) − y_f(0); 0
  when the rearmost axle never passes it. Where the steer axle ends the lane change straight at its
  final offset this is PBS's overshoot beyond that offset; measured against the steer axle's own path
  it stays an off-tracking where a model replaying another's steer drifts laterally (an abstract
  model fed the reference's steer ends 0.2-1.2 m short of the lane: measured against its final
  position that drift would count as an overshoot of 0.4-0.9 m, against 0.16-0.19 m along its path).
- ``high_speed_steady_offtracking`` [m]: in a steady high-speed turn, the offset of the rearmost axle
  from the steer axle's traced path (the distance of ``max_offtracking``'s path, lead-in included),
  positive when the rearmost axle runs outside it (the PBS sign: at speed the semitrailer drifts
  outwards), negative inside; measured at the end of the manoeuvre's plateau (the end of the steady
  part), or at the end of the run without one.

PBS low-speed metrics (:data:`PBS_LOW_SPEED_KEYS`; Australian NTC Performance-Based Standards, "The Standards
and Vehicle Assessment Rules": low-speed swept path, frontal swing, tail swing and steer-tyre friction
demand, measured in the 90° low-speed turn; they are defined on any run). They trace the points of a
:class:`~bayesval.vehicles.outline.BodyOutline` (the ``outline`` argument of :func:`compute_metrics`,
a study's ``[outline]``), placed from the outputs every run has (the headings ψ1 = ∫ψ̇1 dt,
ψ2 = ψ1 − φ and the axle midpoints, :func:`bayesval.vehicles.outline.outline_paths`); "outer" is the
side away from the turn (the sign of ψ1 where |ψ1| is largest). A path is a polyline through its grid
points, extended backwards along the initial tractor axis (the vehicle drove straight before t = 0).
- ``swept_path_width`` [m]: the largest distance of the semitrailer's inner side (every point from its
  rear end to the king pin, at every time) from the path of the tractor's front outer corner, the
  outermost point of the combination in a low-speed turn. In a steady turn about O this is
  R_corner − (R_r − w2/2): the corner's radius less that of the inner side at the semitrailer's
  axle (the point of the side nearest O); while driving straight it is (w1 + w2)/2. The side is
  sampled at most 0.2 m apart (s = 0 at the rearmost axle included), and in time so that none of its
  points moves more than 0.1 m between two samples (the first and last times included), which can
  miss the innermost point by at most (0.1 m)²/(2ρ), 1 mm at a radius ρ = 5 m of the inner side.
- ``frontal_swing`` [m]: the largest distance of the tractor's front outer corner from the path of the
  steer axle's outer wheel (the wheel's path also extended past its end along the final tractor
  axis); straight running gives (w1 − steer_track)/2, a steady turn R_corner − R_wheel.
- ``tail_swing`` [m]: max(0, largest displacement of the semitrailer's rear outer corner outward of
  the line of its initial straight path, the line through its position at t = 0 along the initial
  semitrailer axis); about a fixed centre at distance R_w of the outer side that is
  √(R_w² + r²) − R_w for the rear overhang r, 0 without one.
- ``steer_tyre_friction_demand`` [-]: max_t |F_y,11| / F_z,11, the steer axle's lateral force (sum of
  its wheels, wheel frame; run variable ``fy_11``) over its normal load ``fz_11``: the friction the
  steer tyres demand at low speed, their longitudinal force neglected (PBS compares it with 80 % of
  the tyre-road peak friction). NaN where a run has no ``fy_11`` (:data:`REQUIRES`).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import xarray as xr
from numba import njit, prange

from bayesval.manoeuvres import Manoeuvre
from bayesval.vehicles.outline import SIDE_SPACING, BodyOutline, OutlinePaths, outline_paths

#: the eight metrics of the thesis, in the order of Table 5.4.
METRIC_KEYS: tuple[str, ...] = (
    "peak_yaw_rate_tractor", "peak_yaw_rate_trailer", "peak_lat_acc_tractor", "peak_lat_acc_trailer",
    "rearward_amplification", "rise_time_lat_acc_tractor", "rise_time_lat_acc_trailer",
    "peak_low_speed_offtracking",
)

#: signal name in metric keys -> run variable
SIGNALS: dict[str, str] = {"yaw_rate_tractor": "yaw_rate1", "yaw_rate_trailer": "yaw_rate2",
                           "lat_acc_tractor": "ay1", "lat_acc_trailer": "ay2"}

#: band of the settling time, relative to |M_f| (§3.3: "usually 2 % or 5 %").
SETTLING_BAND = 0.02

EXTRA_KEYS: tuple[str, ...] = tuple(f"{kind}_{sig}" for kind in ("peak_time", "overshoot", "settling_time")
                                    for sig in SIGNALS)

#: the PBS low-speed metrics (module docstring)
PBS_LOW_SPEED_KEYS: tuple[str, ...] = ("swept_path_width", "frontal_swing", "tail_swing",
                                      "steer_tyre_friction_demand")

#: metrics of the standard heavy-vehicle manoeuvres (module docstring)
STANDARD_KEYS: tuple[str, ...] = ("rearward_amplification_yaw_rate", "yaw_damping_ratio",
                                  "understeer_gradient_tractor", *PBS_LOW_SPEED_KEYS)

#: metric key -> the optional run variables (:data:`bayesval.vehicles.outputs.OPTIONAL_VARIABLES`) it
#: needs; without them the metric is NaN, and a study asking for it of a reference whose runs lack
#: them is an error (:func:`missing_variables`)
REQUIRES: dict[str, tuple[str, ...]] = {"steer_tyre_friction_demand": ("fy_11",)}

#: the metrics that trace the body outline
_OUTLINE_KEYS = frozenset(("swept_path_width", "frontal_swing", "tail_swing"))

#: off-tracking metrics of the PBS high-speed standards (module docstring)
PBS_HIGH_SPEED_KEYS: tuple[str, ...] = ("high_speed_transient_offtracking", "high_speed_steady_offtracking")
#: every PBS metric
PBS_KEYS: tuple[str, ...] = (*PBS_LOW_SPEED_KEYS, *PBS_HIGH_SPEED_KEYS)
#: every metric key, in the order above
ALL_KEYS: tuple[str, ...] = tuple(dict.fromkeys((*METRIC_KEYS, *EXTRA_KEYS, *STANDARD_KEYS, *PBS_KEYS)))

#: fit band [m/s²] and wheelbase L1 [m] of the understeer gradient for a manoeuvre that names none
#: (those of :class:`bayesval.manoeuvres.SteadyCircle`)
UNDERSTEER_DEFAULTS = {"ay_min": 0.5, "ay_max": 1.5, "wheelbase": 3.70}

UNITS: dict[str, str] = {
    "rearward_amplification_yaw_rate": "1", "yaw_damping_ratio": "1",
    "understeer_gradient_tractor": "rad/(m/s^2)",
    "swept_path_width": "m", "frontal_swing": "m", "tail_swing": "m", "steer_tyre_friction_demand": "1",
    "peak_yaw_rate_tractor": "rad/s", "peak_yaw_rate_trailer": "rad/s",
    "peak_lat_acc_tractor": "m/s^2", "peak_lat_acc_trailer": "m/s^2", "rearward_amplification": "1",
    "rise_time_lat_acc_tractor": "s", "rise_time_lat_acc_trailer": "s", "peak_low_speed_offtracking": "m",
    "high_speed_transient_offtracking": "m", "high_speed_steady_offtracking": "m",
    **{f"peak_time_{s}": "s" for s in SIGNALS}, **{f"overshoot_{s}": "%" for s in SIGNALS},
    **{f"settling_time_{s}": "s" for s in SIGNALS},
}


#: thesis symbol and name of each metric (§3.3, Table 5.4), as the report and the terminal show it.
LABELS: dict[str, str] = {
    "rearward_amplification_yaw_rate": "RWA_ψ̇ rearward amplification of yaw rate (ISO 14791)",
    "yaw_damping_ratio": "ζ yaw damping ratio (PBS)",
    "understeer_gradient_tractor": "K_us,1 tractor understeer gradient (ISO 14792)",
    "swept_path_width": "LSSP low-speed swept path width (PBS)",
    "frontal_swing": "FS frontal swing of the tractor (PBS)",
    "tail_swing": "TS tail swing of the semitrailer (PBS)",
    "steer_tyre_friction_demand": "STFD steer-tyre friction demand (PBS)",
    "peak_yaw_rate_tractor": "M_p,ψ̇1 peak tractor yaw rate",
    "peak_yaw_rate_trailer": "M_p,ψ̇2 peak semitrailer yaw rate",
    "peak_lat_acc_tractor": "M_p,ay1 peak tractor lateral acc.",
    "peak_lat_acc_trailer": "M_p,ay2 peak semitrailer lateral acc.",
    "rearward_amplification": "RWA_ay rearward amplification",
    "rise_time_lat_acc_tractor": "t_r,ay1 rise time tractor lateral acc.",
    "rise_time_lat_acc_trailer": "t_r,ay2 rise time semitrailer lateral acc.",
    "peak_low_speed_offtracking": "M_p,LSOT peak low-speed off-tracking",
    "high_speed_transient_offtracking": "HSTO high-speed transient off-tracking (PBS)",
    "high_speed_steady_offtracking": "HSSO high-speed steady off-tracking (PBS)",
    **{f"peak_time_{s}": f"peak time of {s.replace('_', ' ')}" for s in SIGNALS},
    **{f"overshoot_{s}": f"overshoot of {s.replace('_', ' ')}" for s in SIGNALS},
    **{f"settling_time_{s}": f"settling time of {s.replace('_', ' ')}" for s in SIGNALS},
}

# ---------------------------------------------------------------------------------------------
# building blocks on (n, n_time) arrays


def peak_abs(y: np.ndarray) -> np.ndarray:
    """M_p = max_t |y| per row (NaN if the row has NaN)."""
    return np.max(np.abs(y), axis=-1)


def peak_time(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Time [s] of max |y| per row, refined between samples by the parabola through the largest
    sample and its neighbours (NaN rows give NaN)."""
    a = np.abs(y)
    k = np.argmax(np.nan_to_num(a, nan=-1.0), axis=-1)
    rows = np.arange(a.shape[0])
    inner = (k > 0) & (k < a.shape[-1] - 1)
    km, kp = np.clip(k - 1, 0, a.shape[-1] - 1), np.clip(k + 1, 0, a.shape[-1] - 1)
    y0, y1, y2 = a[rows, km], a[rows, k], a[rows, kp]
    curv = y0 - 2.0 * y1 + y2
    with np.errstate(invalid="ignore", divide="ignore"):
        shift = np.where(inner & (curv < 0), 0.5 * (y0 - y2) / curv, 0.0)
    h = t[1] - t[0] if t.size > 1 else 0.0
    out = t[k] + np.clip(shift, -0.5, 0.5) * h
    return np.where(np.isnan(a).any(axis=-1), np.nan, out)


def final_value(t: np.ndarray, y: np.ndarray, plateau: tuple[float, float] | None) -> np.ndarray:
    """M_f per row: y at the end of the plateau (linear interpolation), else the last value."""
    if plateau is None:
        return y[:, -1].copy()
    te = min(float(plateau[1]), float(t[-1]))
    k = int(np.clip(np.searchsorted(t, te, side="right") - 1, 0, t.size - 2))
    w = (te - t[k]) / (t[k + 1] - t[k])
    return (1.0 - w) * y[:, k] + w * y[:, k + 1]


def onset_index(steer: np.ndarray) -> np.ndarray:
    """Index of the steering onset per row: the last sample with δ == 0 before δ first departs from 0
    (0 if δ is never 0 at the start or is 0 throughout)."""
    moving = steer != 0.0
    first = np.argmax(moving, axis=-1)
    return np.where(moving.any(axis=-1), np.maximum(first - 1, 0), 0)


def first_crossing(t: np.ndarray, z: np.ndarray, level: float, start: np.ndarray, stop: int) -> np.ndarray:
    """Per row, the first time in [t[start], t[stop]] at which z rises to ``level`` (linear
    interpolation between samples); NaN if it never does."""
    n_t = z.shape[-1]
    idx = np.arange(n_t)
    window = (idx[None, :] >= start[:, None]) & (idx[None, :] <= stop)
    above = (z >= level) & window
    k = np.argmax(above, axis=-1)
    found = above[np.arange(z.shape[0]), k]
    km = np.maximum(k - 1, 0)
    rows = np.arange(z.shape[0])
    z0, z1 = z[rows, km], z[rows, k]
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where((k > start) & (z1 != z0), (level - z0) / (z1 - z0), 1.0)
    tc = t[km] + frac * (t[k] - t[km])
    tc = np.where(k > start, tc, t[k])
    return np.where(found, tc, np.nan)


def rise_time(t: np.ndarray, z: np.ndarray, start: np.ndarray, stop: int,
              low: float = 0.1, high: float = 0.9) -> np.ndarray:
    """t_r [s]: time for z = y/M_f to rise from ``low`` to ``high`` (10 %→90 %, §3.3)."""
    t_low = first_crossing(t, z, low, start, stop)
    t_high = first_crossing(t, z, high, start, stop)
    return t_high - t_low


def overshoot_percent(z: np.ndarray, start: np.ndarray, stop: int) -> np.ndarray:
    """M_OV = (y_p − y_f)/y_f · 100 % (Eq. 3.20), with y_p the largest z over [start, stop]."""
    idx = np.arange(z.shape[-1])
    window = (idx[None, :] >= start[:, None]) & (idx[None, :] <= stop)
    return (np.max(np.where(window, z, -np.inf), axis=-1) - 1.0) * 100.0


def settling_time(t: np.ndarray, z: np.ndarray, start: np.ndarray, stop: int,
                  band: float = SETTLING_BAND) -> np.ndarray:
    """t_s [s] from t[start]: after it, |z − 1| ≤ ``band`` up to index ``stop`` (§3.3); the entry into
    the band is located by linear interpolation of |z − 1|."""
    n, n_t = z.shape
    idx = np.arange(n_t)
    window = (idx[None, :] >= start[:, None]) & (idx[None, :] <= stop)
    err = np.abs(z - 1.0)
    outside = (err > band) & window
    any_out = outside.any(axis=-1)
    last_out = n_t - 1 - np.argmax(outside[:, ::-1], axis=-1)
    k = np.minimum(last_out, n_t - 2)
    rows = np.arange(n)
    e0, e1 = err[rows, k], err[rows, k + 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(e0 != e1, (e0 - band) / (e0 - e1), 0.0)
    ts = t[k] + np.clip(frac, 0.0, 1.0) * (t[k + 1] - t[k]) - t[start]
    ts = np.where(any_out, ts, 0.0)
    ts = np.where(last_out >= stop, np.nan, ts)  # still outside the band at the end of the window
    return np.where(np.isfinite(err[rows, stop]), ts, np.nan)


@njit(cache=True, error_model="numpy")
def _seg_dist2(qx, qy, ax, ay, bx, by):
    dx = bx - ax
    dy = by - ay
    ll = dx * dx + dy * dy
    u = 0.0
    if ll > 0.0:
        u = ((qx - ax) * dx + (qy - ay) * dy) / ll
        u = min(1.0, max(0.0, u))
    ex = ax + u * dx - qx
    ey = ay + u * dy - qy
    return ex * ex + ey * ey


@njit(cache=True, error_model="numpy")
def _last_at_most(s, lo, target):
    """Largest index k >= lo with s[k] <= target (s ascending, s[lo] <= target)."""
    hi = s.size - 1
    if s[hi] <= target:
        return hi
    while hi - lo > 1:  # invariant: s[lo] <= target < s[hi]
        mid = (lo + hi) // 2
        if s[mid] <= target:
            lo = mid
        else:
            hi = mid
    return lo


@njit(cache=True, error_model="numpy")
def _distance_to_path(px, py, s, x, y, hint):
    """Exact distance from (x, y) to the polyline (px, py) with arc length s, and the nearest segment.

    Vertices are visited in order; from vertex j at distance d_j every path point within arc length
    d_j − d* of it is at least d* away (|P(s) − P_j| ≤ s − s_j), so that stretch is skipped. ``hint``
    (a segment likely to be close) gives the initial bound d*.
    """
    n_seg = px.size - 1
    dstar = np.sqrt(_seg_dist2(x, y, px[hint], py[hint], px[hint + 1], py[hint + 1]))
    best_j = hint
    j = 0
    while j < n_seg:
        dj = np.sqrt((px[j] - x) ** 2 + (py[j] - y) ** 2)
        dseg = np.sqrt(_seg_dist2(x, y, px[j], py[j], px[j + 1], py[j + 1]))
        if dseg < dstar:
            dstar = dseg
            best_j = j
        target = s[j] + (dj - dstar)
        if target > s[j + 1]:
            j = max(j + 1, min(_last_at_most(s, j + 1, target), n_seg))
        else:
            j += 1
    return dstar, best_j


@njit(cache=True, error_model="numpy")
def _max_distance_one(px, py, s, qx, qy):
    """max over the queries (qx, qy) of their distance to the polyline (px, py).

    Each query is first tracked locally (descending from the previous query's nearest segment), which
    gives an upper bound of its distance; then, in decreasing order of that bound (one sort, so that
    many queries of about equal distance cost no repeated search for the largest bound), queries get the
    exact distance (:func:`_distance_to_path`) until no remaining bound exceeds the best exact value.
    """
    n_seg = px.size - 1
    nq = qx.size
    bound = np.empty(nq)
    seg = np.empty(nq, dtype=np.int64)
    j = 0
    for q in range(nq):
        x = qx[q]
        y = qy[q]
        dj = _seg_dist2(x, y, px[j], py[j], px[j + 1], py[j + 1])
        while j + 1 < n_seg:
            dn = _seg_dist2(x, y, px[j + 1], py[j + 1], px[j + 2], py[j + 2])
            if dn >= dj:
                break
            j += 1
            dj = dn
        while j > 0:
            dn = _seg_dist2(x, y, px[j - 1], py[j - 1], px[j], py[j])
            if dn >= dj:
                break
            j -= 1
            dj = dn
        bound[q] = np.sqrt(dj)
        seg[q] = j
    # the query of the largest bound first: its exact distance leaves only the few queries whose bound
    # exceeds it, which are then taken in decreasing order of bound (sorting all would cost more than
    # the search itself on the ~10^5 queries of a swept path)
    top = np.argmax(bound)
    best, _ = _distance_to_path(px, py, s, qx[top], qy[top], seg[top])
    rest = np.flatnonzero(bound > best)
    for q in rest[np.argsort(-bound[rest])]:  # exact distances never exceed their bound
        if bound[q] <= best:
            break
        d, _ = _distance_to_path(px, py, s, qx[q], qy[q], seg[q])
        if d > best:
            best = d
    return best


@njit(cache=True, error_model="numpy")
def _polyline(xf, yf, lead_in, lead_out):
    """The polyline (px, py) through the points (xf, yf), extended by a straight lead-in that ends at
    its first vertex, from (xf, yf)[0] − lead_in, and, where lead_out is not 0, a lead-out from its last
    vertex to (xf, yf)[−1] + lead_out; with its arc length s."""
    n_t = xf.size
    has_out = lead_out[0] != 0.0 or lead_out[1] != 0.0
    m = n_t + 1 + (1 if has_out else 0)
    px = np.empty(m)
    py = np.empty(m)
    px[0] = xf[0] - lead_in[0]
    py[0] = yf[0] - lead_in[1]
    px[1:n_t + 1] = xf
    py[1:n_t + 1] = yf
    if has_out:
        px[m - 1] = xf[n_t - 1] + lead_out[0]
        py[m - 1] = yf[n_t - 1] + lead_out[1]
    s = np.empty(m)
    s[0] = 0.0
    for k in range(1, m):
        s[k] = s[k - 1] + np.sqrt((px[k] - px[k - 1]) ** 2 + (py[k] - py[k - 1]) ** 2)
    return px, py, s


@njit(cache=True, error_model="numpy")
def _all_finite(a, i):
    for k in range(a.shape[1]):
        if not np.isfinite(a[i, k]):
            return False
    return True


@njit(cache=True, parallel=True, error_model="numpy")
def _max_distance(xf, yf, xr, yr, lead_in, lead_out, out):
    """Per row i: the largest distance of the query points (xr, yr)[i] from the polyline (xf, yf)[i]
    extended by :func:`_polyline`'s lead-in ``lead_in[i]`` and lead-out ``lead_out[i]``.
    NaN where any coordinate is not finite."""
    for i in prange(xf.shape[0]):
        if not (_all_finite(xf, i) and _all_finite(yf, i) and _all_finite(xr, i) and _all_finite(yr, i)):
            out[i] = np.nan
            continue
        px, py, s = _polyline(xf[i], yf[i], lead_in[i], lead_out[i])
        out[i] = _max_distance_one(px, py, s, xr[i], yr[i])


@njit(cache=True, parallel=True, error_model="numpy")
def _max_side_distance(xf, yf, bx, by, c2, s2, side_s, lead_in, out):
    """Per row i: the largest distance of the points (bx, by)[i, k] + σ (c2, s2)[i, k] of a unit's side
    (σ over ``side_s[i]``, at every time k) from the polyline (xf, yf)[i] with the lead-in ``lead_in[i]``.
    The queries are made here, time by time with the side walked forth and back in turn, so that
    consecutive ones lie close together (short local tracking). NaN where a coordinate is not finite."""
    n_t = bx.shape[1]     # the side's times (they may be fewer than the path's points)
    m = side_s.shape[1]
    for i in prange(xf.shape[0]):
        if not (_all_finite(xf, i) and _all_finite(yf, i) and _all_finite(bx, i) and _all_finite(by, i)
                and _all_finite(c2, i) and _all_finite(s2, i)):
            out[i] = np.nan
            continue
        px, py, s = _polyline(xf[i], yf[i], lead_in[i], np.zeros(2))
        qx = np.empty(n_t * m)
        qy = np.empty(n_t * m)
        for k in range(n_t):
            for j in range(m):
                jj = j if k % 2 == 0 else m - 1 - j
                qx[k * m + j] = bx[i, k] + side_s[i, jj] * c2[i, k]
                qy[k * m + j] = by[i, k] + side_s[i, jj] * s2[i, k]
        out[i] = _max_distance_one(px, py, s, qx, qy)


def max_path_distance(xp: np.ndarray, yp: np.ndarray, xq: np.ndarray, yq: np.ndarray,
                      lead_in: np.ndarray, lead_out: np.ndarray | None = None) -> np.ndarray:
    """max over the query points (xq, yq) (n, Q) of their distance [m] from the path (xp, yp) (n, N),
    per row; the path is extended backwards by the vector ``lead_in`` (n, 2) (the vehicle drove
    straight before t = 0) and, where ``lead_out`` (n, 2) is not 0, forwards from its end."""
    arrs = [np.ascontiguousarray(a, dtype=float) for a in (xp, yp, xq, yq)]
    n = arrs[0].shape[0]
    lead_out = np.zeros((n, 2)) if lead_out is None else lead_out
    out = np.empty(n)
    _max_distance(*arrs, np.ascontiguousarray(lead_in, dtype=float),
                  np.ascontiguousarray(lead_out, dtype=float), out)
    return out


def max_offtracking(xf: np.ndarray, yf: np.ndarray, xr: np.ndarray, yr: np.ndarray) -> np.ndarray:
    """Peak low-speed off-tracking [m] per row: max over t of the distance of the rear point (xr, yr)
    from the polyline traced by the front point (xf, yf), with a lead-in twice the initial distance
    between the points long, along the initial vehicle axis (see module docstring)."""
    xf, yf, xr, yr = (np.asarray(a, dtype=float) for a in (xf, yf, xr, yr))
    lead = np.stack([2.0 * (xf[:, 0] - xr[:, 0]), 2.0 * (yf[:, 0] - yr[:, 0])], axis=-1)
    return max_path_distance(xf, yf, xr, yr, lead)


def _lead(direction: np.ndarray, xa: np.ndarray, ya: np.ndarray, xb: np.ndarray, yb: np.ndarray
          ) -> np.ndarray:
    """A lead vector (n, 2) along the unit ``direction`` (n, 2), twice as long as the largest distance
    between the points (xa, ya) (n,) and (xb, yb) (n, Q) (so it reaches past every query point)."""
    dist = np.sqrt((np.atleast_2d(xb) - xa[:, None]) ** 2 + (np.atleast_2d(yb) - ya[:, None]) ** 2)
    return direction * (2.0 * np.max(dist, axis=-1))[:, None]


def swept_path_width(paths: OutlinePaths) -> np.ndarray:
    """Low-speed swept path width [m] per row: the largest distance of the semitrailer's inner side
    (at every time and every point from its rear end to the king pin) from the path of the tractor's
    front outer corner, the latter extended backwards along the initial tractor axis (module docstring)."""
    psi2, bx, by = paths.psi2, paths.inner_base_x, paths.inner_base_y
    # the side at every `stride`-th time (and the last), so that no point of it moves more than
    # SIDE_SPACING / 2 between two: the largest distance is missed by at most (0.05 m)²/(2ρ) as well
    reach = np.max(np.abs(paths.side_s), axis=-1, initial=0.0)[:, None]
    step = np.hypot(np.diff(bx), np.diff(by)) + reach * np.abs(np.diff(psi2))
    largest = float(np.nanmax(step, initial=0.0)) if step.size else 0.0
    stride = max(int(0.5 * SIDE_SPACING / largest), 1) if largest > 0 else 1
    keep = np.unique(np.r_[np.arange(0, psi2.shape[1], stride), psi2.shape[1] - 1])
    psi2, bx, by = psi2[:, keep], bx[:, keep], by[:, keep]
    c2, s2 = np.cos(psi2), np.sin(psi2)
    q0x = paths.inner_base_x[:, :1] + paths.side_s * c2[:, :1]     # the side at t = 0
    q0y = paths.inner_base_y[:, :1] + paths.side_s * s2[:, :1]
    lead = _lead(paths.e1_start, paths.front_x[:, 0], paths.front_y[:, 0], q0x, q0y)
    arrs = [np.ascontiguousarray(a, dtype=float) for a in (paths.front_x, paths.front_y, bx, by, c2, s2,
                                                            paths.side_s, lead)]
    out = np.empty(paths.front_x.shape[0])
    _max_side_distance(*arrs, out)
    return out


def transient_offtracking(xf: np.ndarray, yf: np.ndarray, xr: np.ndarray, yr: np.ndarray) -> np.ndarray:
    """High-speed transient off-tracking [m] per row: how far the rear point (xr, yr) tracks outside
    the path of the front point, max_t s · (yr(t) − Y_f(xr(t))), at least 0, with Y_f the front
    point's lateral position as a function of ground x along its trace (linear between grid points,
    its first and last values beyond them: the vehicle drove straight before and after) and
    s = sign(yf[-1] − yf[0]) the direction of the lane change (module docstring). Where the front
    point does not move forward all the time (x not increasing) the trace is not a function of x: NaN."""
    xf, yf, xr, yr = (np.asarray(a, dtype=float) for a in (xf, yf, xr, yr))
    out = np.full(xf.shape[0], np.nan)
    for i in range(xf.shape[0]):
        if not (np.all(np.isfinite(xf[i])) and np.all(np.isfinite(yf[i])) and np.all(np.diff(xf[i]) > 0)):
            continue
        side = 1.0 if yf[i, -1] >= yf[i, 0] else -1.0
        trace = np.interp(xr[i], xf[i], yf[i])
        out[i] = max(float(np.max(side * (yr[i] - trace))), 0.0)
    return out


@njit(cache=True, parallel=True, error_model="numpy")
def _side_distance(xf, yf, xr, yr, k, out):
    """Per row, the distance of (xr, yr)[k] from the polyline traced by (xf, yf)[:k + 1] (with the
    lead-in of :func:`_max_distance`), negative when it lies to the left of the path."""
    for i in prange(xf.shape[0]):
        ok = True
        for q in range(k + 1):
            if not (np.isfinite(xf[i, q]) and np.isfinite(yf[i, q]) and np.isfinite(xr[i, q])
                    and np.isfinite(yr[i, q])):
                ok = False
                break
        if not ok:
            out[i] = np.nan
            continue
        ax = xf[i, 0] - xr[i, 0]
        ay = yf[i, 0] - yr[i, 0]
        m = k + 2
        px = np.empty(m)
        py = np.empty(m)
        px[0] = xf[i, 0] - 2.0 * ax
        py[0] = yf[i, 0] - 2.0 * ay
        px[1:] = xf[i, :k + 1]
        py[1:] = yf[i, :k + 1]
        s = np.empty(m)
        s[0] = 0.0
        for q in range(1, m):
            s[q] = s[q - 1] + np.sqrt((px[q] - px[q - 1]) ** 2 + (py[q] - py[q - 1]) ** 2)
        d, j = _distance_to_path(px, py, s, xr[i, k], yr[i, k], m - 2)
        cross = (px[j + 1] - px[j]) * (yr[i, k] - py[j]) - (py[j + 1] - py[j]) * (xr[i, k] - px[j])
        out[i] = -d if cross > 0.0 else d


def steady_offtracking(xf: np.ndarray, yf: np.ndarray, xr: np.ndarray, yr: np.ndarray,
                       yaw_rate: np.ndarray, k: int) -> np.ndarray:
    """High-speed steady off-tracking [m] per row at grid index ``k``: the distance of the rear point
    (xr, yr) from the path traced by the front point (xf, yf) up to ``k``, positive outside the turn
    (the turn's side from the sign of the tractor yaw rate at ``k``; module docstring)."""
    arrs = [np.ascontiguousarray(a, dtype=float) for a in (xf, yf, xr, yr)]
    right = np.empty(arrs[0].shape[0])
    _side_distance(*arrs, int(k), right)
    return right * np.where(np.asarray(yaw_rate, dtype=float)[:, k] < 0.0, -1.0, 1.0)

def frontal_swing(paths: OutlinePaths) -> np.ndarray:
    """Frontal swing [m] per row: the largest distance of the tractor's front outer corner from the path
    of the steer axle's outer wheel, that path extended along the tractor axis before t = 0 and after
    the last time (the corner runs ahead of the wheel)."""
    lead_in = _lead(paths.e1_start, paths.wheel_x[:, 0], paths.wheel_y[:, 0], paths.front_x[:, :1],
                    paths.front_y[:, :1])
    lead_out = _lead(paths.e1_end, paths.wheel_x[:, -1], paths.wheel_y[:, -1], paths.front_x[:, -1:],
                     paths.front_y[:, -1:])
    return max_path_distance(paths.wheel_x, paths.wheel_y, paths.front_x, paths.front_y, lead_in,
                             np.nan_to_num(lead_out))


def tail_swing(paths: OutlinePaths) -> np.ndarray:
    """Tail swing [m] per row: max(0, max_t (c(t) − c(0)) · u), c the semitrailer's rear outer corner
    and u = −side · n2(0) the outward normal of its initial straight path (module docstring)."""
    c2, s2 = np.cos(paths.psi2[:, 0]), np.sin(paths.psi2[:, 0])
    ux, uy = paths.side * s2, -paths.side * c2
    out = ((paths.rear_x - paths.rear_x[:, :1]) * ux[:, None]
           + (paths.rear_y - paths.rear_y[:, :1]) * uy[:, None])
    return np.maximum(np.max(out, axis=-1), 0.0)


def friction_demand(fy: np.ndarray, fz: np.ndarray) -> np.ndarray:
    """Peak friction demand [-] per row: max_t |F_y| / F_z (NaN rows give NaN)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.max(np.abs(fy) / fz, axis=-1)


def _extrema(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Interior local extrema of one row (times, values), refined by the parabola through each extreme
    sample and its neighbours."""
    dy = np.diff(y)
    k = np.flatnonzero((dy[:-1] * dy[1:] < 0) | ((dy[:-1] != 0) & (dy[1:] == 0))) + 1
    y0, y1, y2 = y[k - 1], y[k], y[np.minimum(k + 1, y.size - 1)]
    curv = y0 - 2.0 * y1 + y2
    with np.errstate(invalid="ignore", divide="ignore"):
        shift = np.clip(np.where(curv != 0, 0.5 * (y0 - y2) / curv, 0.0), -0.5, 0.5)
    return t[k] + shift * (t[1] - t[0]), y1 - 0.25 * (y0 - y2) * shift


def log_decrement_damping(t: np.ndarray, y: np.ndarray, start: np.ndarray, floor: float = 1e-5) -> np.ndarray:
    """ζ per row from the free response y(t ≥ t[start]): the extrema of alternating sign larger than
    ``floor`` · max|y| give the half-period log decrements Λ_i = ln|A_i/A_{i+1}|, and
    ζ = Λ̄/√(π² + Λ̄²) with Λ̄ their median; NaN with fewer than two such extrema."""
    out = np.full(y.shape[0], np.nan)
    for i in range(y.shape[0]):
        row = y[i, start[i]:]
        if row.size < 3 or not np.all(np.isfinite(row)):
            continue
        _, a = _extrema(t[start[i]:], row)
        a = a[np.abs(a) > floor * np.max(np.abs(row))]
        alternating = np.flatnonzero(np.sign(a[:-1]) != np.sign(a[1:]))
        if alternating.size == 0:
            continue
        lam = np.median(np.log(np.abs(a[alternating]) / np.abs(a[alternating + 1])))
        out[i] = lam / np.sqrt(np.pi**2 + lam**2)
    return out


def understeer_gradient(steer: np.ndarray, yaw_rate: np.ndarray, vx: np.ndarray, ay: np.ndarray,
                        wheelbase: float, ay_min: float, ay_max: float) -> np.ndarray:
    """K_us [rad/(m/s²)] per row: least-squares slope of δ − L1 ψ̇1/vx1 against a_y1 where
    ay_min ≤ |a_y1| ≤ ay_max (a right turn is mirrored); NaN with fewer than 10 points in the band."""
    sign = np.where(np.nanmean(ay, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        g = sign * (steer - wheelbase * yaw_rate / vx)
    a = sign * ay
    band = (a >= ay_min) & (a <= ay_max)
    count = band.sum(axis=-1)
    w = band.astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        am = np.sum(w * np.nan_to_num(a), axis=-1) / count
        gm = np.sum(w * np.nan_to_num(g), axis=-1) / count
        da = np.where(band, a - am[:, None], 0.0)
        slope = np.sum(da * np.where(band, g - gm[:, None], 0.0), axis=-1) / np.sum(da * da, axis=-1)
    return np.where(count >= 10, slope, np.nan)


# ---------------------------------------------------------------------------------------------
# the Dataset API


def missing_variables(keys: Iterable[str], variables: Iterable[str]) -> dict[str, tuple[str, ...]]:
    """The metrics of ``keys`` whose :data:`REQUIRES` variables are not all among ``variables``, each
    with those it lacks (``<label>/<metric>`` keys count as their metric)."""
    have = set(variables)
    out = {}
    for key in keys:
        lacking = tuple(v for v in REQUIRES.get(key.rpartition("/")[2], ()) if v not in have)
        if lacking:
            out[key] = lacking
    return out


def compute_metrics(run: xr.Dataset, manoeuvre: Manoeuvre, keys: Iterable[str] | None = None,
                    outline: BodyOutline | None = None) -> xr.Dataset:
    """All metrics of a run, per sample: dims (sample,), one variable per key with ``units``.

    ``run`` is a (sample, time) Dataset of :mod:`bayesval.vehicles.outputs`; ``manoeuvre`` supplies
    the plateau window of the final value M_f. Failed samples (``run.failed``) give NaN.
    ``keys`` restricts the result to those metric keys (unknown ones are left out), computing only
    what they need; ``None`` gives every key (:data:`ALL_KEYS`). ``outline`` is the body the PBS
    metrics trace (default: :class:`BodyOutline`'s defaults).
    """
    wanted = set(ALL_KEYS if keys is None else keys)
    t = run["time"].values
    n = run.sizes["sample"]
    failed = run["failed"].values.astype(bool) if "failed" in run else np.zeros(n, bool)
    plateau = manoeuvre.plateau
    stop = t.size - 1 if plateau is None else int(np.clip(np.searchsorted(t, plateau[1] + 1e-9) - 1, 0,
                                                           t.size - 1))
    start = onset_index(np.broadcast_to(run["steer"].values, (n, t.size)))
    t_on = t[start]

    values: dict[str, np.ndarray] = {}
    peaks: dict[str, np.ndarray] = {}
    for sig, var in SIGNALS.items():
        y = np.asarray(run[var].values, dtype=float)
        peaks[sig] = peak_abs(y)
        if f"peak_time_{sig}" in wanted:
            values[f"peak_time_{sig}"] = peak_time(t, y) - t_on
        normalised = {f"overshoot_{sig}", f"settling_time_{sig}", f"rise_time_{sig}"} & wanted
        if not normalised:
            continue
        with np.errstate(invalid="ignore", divide="ignore"):
            z = y / final_value(t, y, plateau)[:, None]
        if f"overshoot_{sig}" in wanted:
            values[f"overshoot_{sig}"] = overshoot_percent(z, start, stop)
        if f"settling_time_{sig}" in wanted:
            values[f"settling_time_{sig}"] = settling_time(t, z, start, stop)
        if sig.startswith("lat_acc") and f"rise_time_{sig}" in wanted:
            values[f"rise_time_{sig}"] = rise_time(t, z, start, stop)

    values["peak_yaw_rate_tractor"] = peaks["yaw_rate_tractor"]
    values["peak_yaw_rate_trailer"] = peaks["yaw_rate_trailer"]
    values["peak_lat_acc_tractor"] = peaks["lat_acc_tractor"]
    values["peak_lat_acc_trailer"] = peaks["lat_acc_trailer"]
    with np.errstate(invalid="ignore", divide="ignore"):
        values["rearward_amplification"] = peaks["lat_acc_trailer"] / peaks["lat_acc_tractor"]
    with np.errstate(invalid="ignore", divide="ignore"):
        values["rearward_amplification_yaw_rate"] = peaks["yaw_rate_trailer"] / peaks["yaw_rate_tractor"]
    if "yaw_damping_ratio" in wanted:
        steer = np.broadcast_to(run["steer"].values, (n, t.size))
        moving = steer != 0.0
        free = np.where(moving.any(axis=-1), t.size - 1 - np.argmax(moving[:, ::-1], axis=-1), 0)
        values["yaw_damping_ratio"] = log_decrement_damping(t, np.asarray(run["articulation"].values, float),
                                                            free)
    if "understeer_gradient_tractor" in wanted:
        opts = {k: float(getattr(manoeuvre, k, v)) for k, v in UNDERSTEER_DEFAULTS.items()}
        values["understeer_gradient_tractor"] = understeer_gradient(
            np.broadcast_to(run["steer"].values, (n, t.size)), run["yaw_rate1"].values,
            np.broadcast_to(run["vx1"].values, (n, t.size)), run["ay1"].values, **opts)
    if "peak_low_speed_offtracking" in wanted:
        values["peak_low_speed_offtracking"] = max_offtracking(
            run["x_front_axle"].values, run["y_front_axle"].values,
            run["x_rear_axle"].values, run["y_rear_axle"].values)
    if _OUTLINE_KEYS & wanted:
        names = ("yaw_rate1", "articulation", "x_front_axle", "y_front_axle", "x_rear_axle", "y_rear_axle")
        paths = outline_paths(t, {k: run[k].values for k in names}, outline or BodyOutline())
        for key, metric in (("swept_path_width", swept_path_width), ("frontal_swing", frontal_swing),
                            ("tail_swing", tail_swing)):
            if key in wanted:
                values[key] = metric(paths)
    if "steer_tyre_friction_demand" in wanted:
        values["steer_tyre_friction_demand"] = (
            friction_demand(run["fy_11"].values, np.broadcast_to(run["fz_11"].values, (n, t.size)))
            if "fy_11" in run else np.full(n, np.nan))

    if "high_speed_transient_offtracking" in wanted:
        values["high_speed_transient_offtracking"] = transient_offtracking(
            run["x_front_axle"].values, run["y_front_axle"].values, run["x_rear_axle"].values,
            run["y_rear_axle"].values)
    if "high_speed_steady_offtracking" in wanted:
        values["high_speed_steady_offtracking"] = steady_offtracking(
            run["x_front_axle"].values, run["y_front_axle"].values, run["x_rear_axle"].values,
            run["y_rear_axle"].values, run["yaw_rate1"].values, stop)

    # Built in one go: adding variables one at a time re-aligns the Dataset on every assignment.
    data = {key: ("sample", np.where(failed, np.nan, values[key]).astype(float), {"units": UNITS[key]})
            for key in ALL_KEYS if key in wanted}
    return xr.Dataset(data, coords={"sample": run["sample"].values},
                      attrs={"manoeuvre": manoeuvre.name, "model": run.attrs.get("model", "")})


def metrics_dict(metrics: xr.Dataset, sample: int = 0) -> dict[str, float]:
    """One sample's metrics as a plain ``{key: value}`` dict in SI units (the ``--json`` output)."""
    return {k: float(metrics[k].values[sample]) for k in metrics.data_vars}
