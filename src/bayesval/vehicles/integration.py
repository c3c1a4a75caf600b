"""Fixed-step classical Runge–Kutta (RK4) helpers shared by the batched vehicle simulators.

A model integrates on the uniform grid t_k = k·h of :meth:`Manoeuvre.time_grid`. RK4 evaluates the
right-hand side at t_k, t_k + h/2 (twice) and t_k + h, so every input signal is needed on the
*stage grid* t_0, t_0 + h/2, t_1, …, t_N (2N + 1 points, index 2k ↔ t_k, 2k + 1 ↔ t_k + h/2):

- analytic inputs (the steering angle δ(t) of a manoeuvre) are evaluated there exactly
  (:func:`stage_times`), which keeps the method fourth order;
- tabulated inputs given only on the grid (a reference run's speed and axle loads) are linearly
  interpolated (:func:`to_stage_grid`), and their time derivative is the slope of that interpolant
  (:func:`stage_slopes`).

:func:`make_rk4` builds the one compiled RK4 time loop both models integrate with (stages, update by
:func:`rk4_combine`, divergence check, the model's own failure check), around the model's right-hand
side and output writer.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from bayesval.errors import ParameterError


def stage_times(t: np.ndarray) -> np.ndarray:
    """The RK4 stage grid (2N + 1,) [s] of a uniform grid ``t`` (N + 1,) [s]."""
    t = np.asarray(t, dtype=float)
    out = np.empty(2 * t.size - 1)
    out[0::2] = t
    out[1::2] = 0.5 * (t[:-1] + t[1:])
    return out


def steer_on_stage_grid(manoeuvre, t_stage: np.ndarray) -> np.ndarray:
    """The manoeuvre's road-wheel angle δ [rad] at the stage times ``t_stage`` [s]; a non-finite value
    raises :class:`ParameterError` naming the time, before any integration."""
    steer = np.asarray(manoeuvre.steer(t_stage), dtype=float)
    bad = np.flatnonzero(~np.isfinite(steer))
    if bad.size:
        raise ParameterError("steer", float(steer[bad[0]]),
                             f"steering angle must be finite (at t = {t_stage[bad[0]]:g} s)", manoeuvre.name)
    return steer


def to_stage_grid(values: np.ndarray) -> np.ndarray:
    """Linearly interpolate ``values`` (..., N + 1), given on the grid, to the stage grid (..., 2N + 1)."""
    values = np.asarray(values, dtype=float)
    out = np.empty(values.shape[:-1] + (2 * values.shape[-1] - 1,))
    out[..., 0::2] = values
    out[..., 1::2] = 0.5 * (values[..., :-1] + values[..., 1:])
    return out


def cubic_to_stage_grid(values: np.ndarray) -> np.ndarray:
    """``values`` (..., N + 1) given on the grid, on the stage grid (..., 2N + 1): the grid values
    unchanged, the midpoints from the cubic through the four nearest grid values,
    v_{k+1/2} = (−v_{k−1} + 9 v_k + 9 v_{k+1} − v_{k+2})/16 (exact for cubics: fourth order, as RK4),
    and from the quadratic through the three nearest in the first and last intervals,
    (3 v_0 + 6 v_1 − v_2)/8. Used for a steer that exists only on the grid (a closed-loop reference
    run's), where linear interpolation would lower the integration to second order."""
    values = np.asarray(values, dtype=float)
    if values.shape[-1] < 4:
        return to_stage_grid(values)
    v = values
    out = np.empty(v.shape[:-1] + (2 * v.shape[-1] - 1,))
    out[..., 0::2] = v
    out[..., 3:-3:2] = (-v[..., :-3] + 9.0 * v[..., 1:-2] + 9.0 * v[..., 2:-1] - v[..., 3:]) / 16.0
    out[..., 1] = (3.0 * v[..., 0] + 6.0 * v[..., 1] - v[..., 2]) / 8.0
    out[..., -2] = (3.0 * v[..., -1] + 6.0 * v[..., -2] - v[..., -3]) / 8.0
    return out


def stage_slopes(values: np.ndarray, h: float) -> np.ndarray:
    """Time derivative [unit/s] of the piecewise-linear interpolant of ``values`` (..., N + 1) on the
    stage grid (..., 2N + 1): the segment slope at midpoints, the mean of the adjacent slopes at grid
    points (one-sided at the ends)."""
    values = np.asarray(values, dtype=float)
    slope = np.diff(values, axis=-1) / h
    out = np.empty(values.shape[:-1] + (2 * values.shape[-1] - 1,))
    out[..., 1::2] = slope
    out[..., 2:-2:2] = 0.5 * (slope[..., :-1] + slope[..., 1:])
    out[..., 0] = slope[..., 0]
    out[..., -1] = slope[..., -1]
    return out


@njit(cache=True, error_model="numpy")
def rk4_combine(y: np.ndarray, k1: np.ndarray, k2: np.ndarray, k3: np.ndarray, k4: np.ndarray,
                h: float, out: np.ndarray) -> None:
    """out = y + h/6 · (k1 + 2 k2 + 2 k3 + k4) (classical RK4 update); ``out`` may alias ``y``."""
    for j in range(y.size):
        out[j] = y[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


#: failure code of a sample whose state became non-finite (NaN/inf); a model's own codes are larger.
NONFINITE = 1


def make_rk4(rhs, observe, check):
    """Compile the fixed-step classical RK4 driver of one model, for one sample at a time.

    The model supplies three compiled (``numba.njit``) functions. ``a0 … a9`` are the model's own
    arguments (its parameter row, inputs on the stage grid, output arrays, scratch, sample index),
    which the driver hands on unchanged:

    - ``rhs(y, j, dy, aux, a0, …, a9)``: writes dx/dt at state ``y`` and stage-grid index ``j``
      (2k ↔ t_k, 2k + 1 ↔ t_k + h/2, see :func:`stage_times`) into ``dy``; ``aux`` receives what
      the model derives at that state (accelerations, load transfer, …);
    - ``observe(k, y, aux, a0, …, a9)``: records grid point t_k from its state and the ``aux`` of
      the first stage there;
    - ``check(y, a0, …, a9) -> int``: 0 while the state is admissible, else the model's failure
      code (> :data:`NONFINITE`).

    The returned ``integrate(y, h, n_t, aux, a0, …, a9) -> (code, step)`` advances ``y`` (the state
    at t_0, updated in place) over the grid t_0 … t_{n_t − 1} with step ``h`` [s] and observes every
    grid point. It stops at the first step whose result is non-finite (code :data:`NONFINITE`) or
    fails ``check``, and returns that code and the index of the first grid point not observed;
    (0, -1) when every point was observed. Stages: k1 = f(t_k, y), k2 = f(t_k + h/2, y + h/2 k1),
    k3 = f(t_k + h/2, y + h/2 k2), k4 = f(t_k + h, y + h k3), then :func:`rk4_combine`.

    Each model binds its driver once at import and calls it from its own cached ``prange`` kernel:
    a function passed as an argument would defeat numba's on-disk cache. The model's data travel as
    ten separate arguments rather than one tuple because numba reference-counts every array taken
    out of a tuple, which made the abstract model's integration 2.4 times slower.
    """

    @njit(error_model="numpy")
    def integrate(y, h, n_t, aux, a0, a1, a2, a3, a4, a5, a6, a7, a8, a9):
        n = y.size
        ys = np.empty(n)
        k1 = np.empty(n)
        k2 = np.empty(n)
        k3 = np.empty(n)
        k4 = np.empty(n)
        for k in range(n_t):
            j = 2 * k
            rhs(y, j, k1, aux, a0, a1, a2, a3, a4, a5, a6, a7, a8, a9)
            observe(k, y, aux, a0, a1, a2, a3, a4, a5, a6, a7, a8, a9)
            if k == n_t - 1:
                break
            for a in range(n):
                ys[a] = y[a] + 0.5 * h * k1[a]
            rhs(ys, j + 1, k2, aux, a0, a1, a2, a3, a4, a5, a6, a7, a8, a9)
            for a in range(n):
                ys[a] = y[a] + 0.5 * h * k2[a]
            rhs(ys, j + 1, k3, aux, a0, a1, a2, a3, a4, a5, a6, a7, a8, a9)
            for a in range(n):
                ys[a] = y[a] + h * k3[a]
            rhs(ys, j + 2, k4, aux, a0, a1, a2, a3, a4, a5, a6, a7, a8, a9)
            rk4_combine(y, k1, k2, k3, k4, h, y)
            code = 0
            for a in range(n):
                if not np.isfinite(y[a]):
                    code = NONFINITE
            if code == 0:
                code = check(y, a0, a1, a2, a3, a4, a5, a6, a7, a8, a9)
            if code != 0:
                return code, k + 1
        return 0, -1

    return integrate


@njit(cache=True, error_model="numpy")
def lagrange_nb(ts: np.ndarray, values: np.ndarray, m: int, target: float, out: np.ndarray) -> None:
    """``out`` (channel,) = the Lagrange polynomial through the ``m`` points ``ts[:m]``,
    ``values[:, :m]`` (channel, point), at ``target``."""
    out[:] = 0.0
    for i in range(m):
        w = 1.0
        for j in range(m):
            if j != i:
                w *= (target - ts[j]) / (ts[i] - ts[j])
        for c in range(values.shape[0]):
            out[c] += w * values[c, i]
