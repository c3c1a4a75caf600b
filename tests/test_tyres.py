"""Magic-Formula lateral tyre model: closed forms, limits and symmetry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from bayesval.vehicles.tyres import (
    MagicFormulaLateral,
    cornering_stiffness,
    cos_nb,
    friction_coefficient,
    lateral_force,
    lateral_force_nb,
    sin_nb,
)

TYRE = MagicFormulaLateral()
LOADS = np.array([2000.0, 5000.0, 15000.0, 29912.0, 40000.0])


def test_cornering_stiffness_matches_the_sin_2_atan_closed_form():
    fz0 = TYRE.FNOMIN
    expected = TYRE.PKY1 * fz0 * np.sin(2 * np.arctan(LOADS / (TYRE.PKY2 * fz0)))
    np.testing.assert_allclose(cornering_stiffness(LOADS, TYRE), expected, rtol=1e-13)
    np.testing.assert_allclose(cornering_stiffness(LOADS, TYRE, lky=0.8), 0.8 * expected, rtol=1e-13)


def test_slope_of_the_force_at_zero_slip_is_the_cornering_stiffness():
    h = 1e-7
    slope = (lateral_force(h, LOADS, TYRE) - lateral_force(-h, LOADS, TYRE)) / (2 * h)
    np.testing.assert_allclose(slope, cornering_stiffness(LOADS, TYRE), rtol=1e-6)


def test_force_saturates_at_d_sin_c_pi_over_2():
    # for E < 1 the argument of sin tends to C*pi/2 as the slip grows without bound
    d = friction_coefficient(LOADS, TYRE, lmu=0.7) * LOADS
    limit = d * math.sin(TYRE.PCY1 * math.pi / 2)
    np.testing.assert_allclose(lateral_force(1e7, LOADS, TYRE, lmu=0.7), limit, rtol=1e-5)


def test_force_is_odd_in_slip_and_zero_without_load():
    a = np.linspace(-0.3, 0.3, 61)
    f = lateral_force(a[:, None], LOADS[None, :], TYRE)
    np.testing.assert_allclose(f, -f[::-1], atol=1e-9)
    assert np.all(lateral_force(a, 0.0, TYRE) == 0.0)
    assert np.all(lateral_force(a, -100.0, TYRE) == 0.0)


def test_friction_and_cornering_coefficient_fall_with_load():
    mu = friction_coefficient(LOADS, TYRE)
    assert np.all(np.diff(mu) < 0)
    np.testing.assert_allclose(mu[3], TYRE.PDY1, rtol=1e-14)        # mu = PDY1 at the nominal load
    ccy = cornering_stiffness(LOADS, TYRE) / LOADS                   # degressive: Ky/Fz falls
    assert np.all(np.diff(ccy) < 0)
    assert ccy[0] == pytest.approx(2 * TYRE.PKY1 / TYRE.PKY2, rel=0.01)  # low-load limit 2 PKY1/PKY2


def test_force_is_monotonic_in_slip_over_the_measured_range():
    a = np.linspace(0.0, 0.19, 200)   # ALPMAX of the property file
    f = lateral_force(a, 20000.0, TYRE)
    assert np.all(np.diff(f) > 0)


def test_kernel_is_callable_from_compiled_code():
    tp = TYRE.packed()

    @njit
    def total(alphas, fz):
        s = 0.0
        for a in alphas:
            s += lateral_force_nb(a, fz, tp, 1.0, 1.0)
        return s

    alphas = np.array([0.01, 0.02, -0.005])
    assert total(alphas, 10000.0) == pytest.approx(lateral_force(alphas, 10000.0, TYRE).sum(), rel=1e-12)


def test_inlined_elementary_functions_are_accurate_to_double_precision():
    y = np.linspace(-20.0, 20.0, 40001)
    np.testing.assert_allclose([sin_nb(v) for v in y], np.sin(y), rtol=0, atol=2e-15)
    np.testing.assert_allclose([cos_nb(v) for v in y], np.cos(y), rtol=0, atol=2e-15)


def test_force_equals_the_magic_formula_written_out_in_numpy():
    # the kernel evaluates the outer arctangent by the addition theorem; compare with the formula
    a = np.concatenate([np.linspace(-1.0, 1.0, 2001), np.geomspace(1e-9, 1e4, 200)])[:, None]
    fz = np.array([1000.0, 5000.0, 20000.0, 40000.0, 100000.0])[None, :]
    t = TYRE
    dfz = (fz - t.FNOMIN) / t.FNOMIN
    ky = t.PKY1 * t.FNOMIN * np.sin(2 * np.arctan(fz / (t.PKY2 * t.FNOMIN))) * 0.8
    d = (t.PDY1 + t.PDY2 * dfz) * 0.7 * fz
    e = np.minimum(t.PEY1 + t.PEY2 * dfz, 1.0)
    x = ky / (t.PCY1 * d) * a
    expected = d * np.sin(t.PCY1 * np.arctan(x - e * (x - np.arctan(x))))
    np.testing.assert_allclose(lateral_force(a, fz, TYRE, lky=0.8, lmu=0.7), expected, rtol=1e-14, atol=1e-9)
