"""The shared RK4 driver (:func:`bayesval.vehicles.integration.make_rk4`) against closed forms: the
RK4 amplification factor on y' = λy, exactness for a cubic in t, the stage-grid indexing, and the
failure codes and steps."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from bayesval.errors import ParameterError
from bayesval.manoeuvres import Manoeuvre, NinetyDegreeTurn
from bayesval.vehicles.integration import NONFINITE, make_rk4, stage_times, steer_on_stage_grid

LIMIT_EXCEEDED = 2


# the model's ten arguments: lam, power (dy/dt = lam·y + t^power), stage times, output, limit, rest unused
@njit
def _rhs(y, j, dy, aux, lam, power, t_stage, out, limit, a5, a6, a7, a8, a9):
    dy[0] = lam * y[0] + (t_stage[j] ** power if power >= 0 else 0.0)
    aux[0] = t_stage[j]


@njit
def _observe(k, y, aux, lam, power, t_stage, out, limit, a5, a6, a7, a8, a9):
    out[0, k] = y[0]
    out[1, k] = aux[0]


@njit
def _check(y, lam, power, t_stage, out, limit, a5, a6, a7, a8, a9):
    return LIMIT_EXCEEDED if abs(y[0]) > limit else 0


_rk4 = make_rk4(_rhs, _observe, _check)


def _run(lam, power, h, n_t, y0=1.0, limit=np.inf):
    t = np.arange(n_t) * h
    out = np.full((2, n_t), np.nan)
    code, step = _rk4(np.array([y0]), h, n_t, np.empty(1), lam, power, stage_times(t), out, limit,
                      0.0, 0.0, 0.0, 0.0, 0.0)
    return code, step, out, t


def test_linear_decay_follows_the_rk4_amplification_factor():
    lam, h, n_t = -1.3, 0.1, 41
    code, step, out, t = _run(lam, -1, h, n_t)
    z = lam * h
    factor = 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24          # one classical RK4 step on y' = λy
    assert (code, step) == (0, -1)
    np.testing.assert_allclose(out[0], factor ** np.arange(n_t), rtol=1e-13)
    # fourth order: relative error |z|^5/120 = 3.1e-7 per step, 1.2e-5 after 40 steps
    np.testing.assert_allclose(out[0], np.exp(lam * t), rtol=1.5e-5)
    np.testing.assert_array_equal(out[1], t)                    # observed at the stage of t_k


def test_a_cubic_forcing_is_integrated_exactly():
    # RK4 on y' = t^3 is Simpson's rule, exact for cubics: y(t_k) = t_k^4 / 4 (midpoints used)
    code, step, out, t = _run(0.0, 3, 0.25, 13, y0=0.0)
    assert code == 0
    np.testing.assert_allclose(out[0], t**4 / 4, rtol=1e-14, atol=1e-15)


def test_the_model_check_stops_at_the_first_step_past_the_limit():
    lam, h = 1.0, 0.1
    code, step, out, _ = _run(lam, -1, h, 50, limit=2.0)
    z = lam * h
    values = (1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24) ** np.arange(50)
    first = int(np.flatnonzero(values > 2.0)[0])
    assert (code, step) == (LIMIT_EXCEEDED, first)
    assert np.isfinite(out[0, :first]).all() and np.isnan(out[0, first:]).all()  # not observed


def test_a_non_finite_state_is_reported_before_the_model_check():
    code, step, out, _ = _run(1e308, -1, 1.0, 5, limit=np.inf)
    assert (code, step) == (NONFINITE, 1)
    assert out[0, 0] == 1.0 and np.isnan(out[0, 1:]).all()


def test_stage_times_interleave_grid_points_and_midpoints():
    t = np.linspace(0.0, 1.0, 5)
    np.testing.assert_allclose(stage_times(t), np.linspace(0.0, 1.0, 9), rtol=0, atol=1e-15)


class _NaNSteer(Manoeuvre):
    def steer(self, t):
        return np.where(np.asarray(t) > 0.5, np.nan, 0.0)


def test_the_steering_input_must_be_finite_on_the_stage_grid():
    t = stage_times(np.linspace(0.0, 1.0, 11))
    np.testing.assert_array_equal(steer_on_stage_grid(NinetyDegreeTurn(), t), NinetyDegreeTurn().steer(t))
    with pytest.raises(ParameterError) as err:
        steer_on_stage_grid(_NaNSteer(duration=1.0), t)
    assert err.value.field == "steer" and "t = 0.55 s" in err.value.reason
