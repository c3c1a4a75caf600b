"""Steering inputs (thesis §5.2.1, Eq. 5.1) and their validation."""

from __future__ import annotations

import numpy as np
import pytest

from bayesval.errors import ParameterError
from bayesval.manoeuvres import (
    KMH,
    ConstantSteer,
    NinetyDegreeTurn,
    StepSteer,
    TabulatedSteer,
    make_manoeuvre,
)


def test_ninety_degree_turn_follows_eq_5_1_with_shifted_time():
    m = NinetyDegreeTurn()
    a, t0, t1, t2, t3 = 0.07, 2.0, 4.5, 12.5, 15.0
    assert (m.amplitude, m.t0, m.t1, m.t2, m.t3, m.duration) == (a, t0, t1, t2, t3, 17.0)
    assert m.speed == pytest.approx(30 / 3.6)
    t = np.linspace(t0, t1, 101)
    tau = t - t0
    np.testing.assert_allclose(m.steer(t), 3 * a / (t1 - t0) ** 2 * tau**2 - 2 * a / (t1 - t0) ** 3 * tau**3,
                               atol=1e-15)
    t = np.linspace(t2, t3, 101)
    tau = t - t2
    want = a - 3 * a / (t3 - t2) ** 2 * tau**2 + 2 * a / (t3 - t2) ** 3 * tau**3
    np.testing.assert_allclose(m.steer(t), want, atol=1e-15)
    np.testing.assert_array_equal(m.steer(np.array([0.0, 1.0, 2.0, 15.0, 16.0, 17.0])), 0.0)
    np.testing.assert_allclose(m.steer(np.linspace(t1, t2, 50)), a, rtol=1e-15)
    assert m.plateau == (t1, t2)


def test_ninety_degree_turn_is_c1_continuous():
    m = NinetyDegreeTurn()
    h = 1e-6
    for tk in (m.t0, m.t1, m.t2, m.t3):
        left = (m.steer(tk) - m.steer(tk - h)) / h
        right = (m.steer(tk + h) - m.steer(tk)) / h
        assert abs(left) < 1e-6 and abs(right) < 1e-6
    t = np.linspace(0, 17, 17001)
    assert np.max(np.abs(np.diff(m.steer(t)))) < 0.07 * 1.5 / 2500 * 1.01  # max slope 1.5 A / T


def test_time_grid_is_uniform_and_checks_dt():
    m = NinetyDegreeTurn()
    t = m.time_grid(0.01)
    assert t.size == 1701 and t[0] == 0.0 and t[-1] == 17.0
    np.testing.assert_allclose(np.diff(t), 0.01, rtol=1e-9)
    with pytest.raises(ParameterError, match="dt"):
        m.time_grid(0.03)
    with pytest.raises(ParameterError, match="dt"):
        m.time_grid(-0.01)


def test_constant_and_step_steer_hold_their_amplitude():
    c = ConstantSteer(amplitude=0.03, t_start=1.0, ramp=2.0, duration=20.0)
    assert c.steer(0.5) == 0.0 and c.steer(2.0) == pytest.approx(0.015) and c.steer(10.0) == 0.03
    assert c.plateau == (3.0, 20.0)
    s = StepSteer(amplitude=-0.05, t_step=1.0, rise=0.1, duration=5.0)
    assert s.steer(1.0) == 0.0 and s.steer(1.05) == pytest.approx(-0.025) and s.steer(4.0) == -0.05
    assert s.plateau == pytest.approx((1.1, 5.0))


def test_tabulated_steer_interpolates_and_validates():
    m = TabulatedSteer.from_arrays([0, 1, 3], [0.0, 0.02, 0.02], speed=10 * KMH, plateau=(1.0, 3.0))
    assert m.duration == 3.0 and m.plateau == (1.0, 3.0)
    np.testing.assert_allclose(m.steer(np.array([0.5, 2.0, 5.0])), [0.01, 0.02, 0.02])
    with pytest.raises(ParameterError, match=r"angles\[1\]"):
        TabulatedSteer.from_arrays([0, 1, 2], [0.0, np.nan, 0.0])
    with pytest.raises(ParameterError, match="times"):
        TabulatedSteer.from_arrays([0, 2, 1], [0.0, 0.0, 0.0])


@pytest.mark.parametrize("kwargs, field", [
    ({"duration": 0.0}, "duration"),
    ({"speed": -1.0}, "speed"),
    ({"amplitude": float("nan")}, "amplitude"),
    ({"t1": 1.0}, "t0..t3"),
])
def test_bad_turn_parameters_name_the_field(kwargs, field):
    with pytest.raises(ParameterError) as exc:
        NinetyDegreeTurn(**kwargs)
    assert exc.value.field == field


def test_make_manoeuvre_by_name():
    m = make_manoeuvre("ninety-degree-turn", amplitude=0.05, speed=None)
    assert isinstance(m, NinetyDegreeTurn) and m.amplitude == 0.05 and m.speed == pytest.approx(30 / 3.6)
    assert isinstance(make_manoeuvre("step-steer"), StepSteer)
    with pytest.raises(ParameterError, match="manoeuvre"):
        make_manoeuvre("slalom")


def test_a_time_grid_of_more_than_a_million_steps_is_an_error_not_an_allocation():
    from bayesval.manoeuvres import MAX_TIME_STEPS, StepSteer

    assert StepSteer(duration=10_000.0).time_grid(0.01).size == MAX_TIME_STEPS + 1
    for duration, dt in ((1e7, 0.01), (10.0, 1e-9)):
        with pytest.raises(ParameterError, match="more than 1,000,000: raise dt or shorten the duration"):
            StepSteer(duration=duration).time_grid(dt)
