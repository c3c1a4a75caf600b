"""Fixed-step classical Runge–Kutta (RK4) helpers shared by the batched vehicle simulators.

A model integrates on the uniform grid t_k = k·h of :meth:`Manoeuvre.time_grid`. RK4 evaluates the
right-hand side at t_k, t_k + h/2 (twice) and t_k + h, so every input signal is needed on the
*stage grid* t_0, t_0 + h/2, t_1, …, t_N (2N + 1 points, index 2k ↔ t_k, 2k + 1 ↔ t_k + h/2):

- analytic inputs (the steering angle δ(t) of a manoeuvre) are evaluated there exactly
  (:func:`stage_times`), which keeps the method fourth order;
- tabulated inputs given only on the grid (a reference run's speed and axle loads) are linearly
  interpolated (:func:`to_stage_grid`), and their time derivative is the slope of that interpolant
  (:func:`stage_slopes`).

:func:`rk4_combine` is the final RK4 update, compiled so the per-sample loops of the models can call it.
"""

from __future__ import annotations

import numpy as np
from numba import njit


def stage_times(t: np.ndarray) -> np.ndarray:
    """The RK4 stage grid (2N + 1,) [s] of a uniform grid ``t`` (N + 1,) [s]."""
    t = np.asarray(t, dtype=float)
    out = np.empty(2 * t.size - 1)
    out[0::2] = t
    out[1::2] = 0.5 * (t[:-1] + t[1:])
    return out


def to_stage_grid(values: np.ndarray) -> np.ndarray:
    """Linearly interpolate ``values`` (..., N + 1), given on the grid, to the stage grid (..., 2N + 1)."""
    values = np.asarray(values, dtype=float)
    out = np.empty(values.shape[:-1] + (2 * values.shape[-1] - 1,))
    out[..., 0::2] = values
    out[..., 1::2] = 0.5 * (values[..., :-1] + values[..., 1:])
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
