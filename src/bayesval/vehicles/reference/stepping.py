"""One sample of the reference model advanced step by step, for drivers that own the time loop (the
exported FMU, :mod:`bayesval.vehicles.reference_fmu`): the same compiled RK4 driver and right-hand
side as :func:`bayesval.vehicles.reference.kernel.simulate_batch_nb`, on a grid of ``n_t`` points."""

from __future__ import annotations

import numpy as np
from numba import njit

from bayesval.vehicles.reference.kernel import N_WORK, _rk4
from bayesval.vehicles.reference.layout import N_AUX


@njit(cache=True, error_model="numpy")
def advance_nb(x, dt, n_t, p, steer_half, vref, tp, flags, geo, out, events):
    """Observe the state ``x`` (updated in place) at t_0 and advance it ``n_t − 1`` RK4 steps of
    ``dt`` [s]; ``steer_half`` (2 n_t − 1,) holds δ [rad] on the stage grid, ``out`` (N_OUT, 1, n_t)
    receives the outputs, ``events`` (1, N_EVENTS) the first grid points of the ``EV_*`` events.
    Returns (failure code, first grid point not reached), (0, −1) when all were."""
    return _rk4(x, dt, n_t, np.empty(N_AUX), p, steer_half, vref, tp, flags, np.empty(N_WORK), out,
                np.int64(0), geo, events)
