"""Load-dependent cornering coefficients of the abstract model, Ccy_i(Fz_i) = Ccy_i (1 + k_i (r_i − 1)),
r_i = Fz_i/Fz_i,0, and the test cases' ``factors``: k = 0 is the thesis's model bit for bit, a k ≠ 0 is
the same model with the coefficient the formula gives (computed here independently), bad k are named, and k is
settable everywhere the other parameters are."""

from __future__ import annotations

import numpy as np
import pytest

from bayesval.campaign import loads_study
from bayesval.campaign.config import StudyConfigError
from bayesval.errors import ParameterError
from bayesval.manoeuvres import StepSteer
from bayesval.vehicles.inputs import DriveInputs
from bayesval.vehicles.params import AbstractParams, G
from bayesval.vehicles.single_track import simulate_abstract, static_axle_loads

MAN = StepSteer(amplitude=0.05, duration=4.0)
VARS = ("yaw_rate1", "yaw_rate2", "ay1", "ay2", "articulation", "y_rear_axle")


def _inputs(payload_kg: np.ndarray) -> DriveInputs:
    """Static loads with a payload at the semitrailer CoG (lever rule written out here); m_add per unit
    from the change of its axle loads (§4.2). ``payload_kg[0]`` is 0 (the zero-payload loads)."""
    p = AbstractParams()
    t = MAN.time_grid(0.01)
    lbar = (p.l21 + p.l22 + p.l23) / 3
    m2 = p.m2 + payload_kg
    fk = m2 * G * lbar / (p.lc21 + lbar)
    f2 = m2 * G * p.lc21 / (3 * (p.lc21 + lbar))
    f11 = (p.m1 * G * p.l12 + fk * (p.l12 - p.lc12)) / (p.l11 + p.l12)
    f12 = p.m1 * G + fk - f11
    fz = np.stack([f11, f12, f2, f2, f2], axis=1)
    m_add = np.stack([fz[:, :2].sum(axis=1) - fz[0, :2].sum(),
                      fz[:, 2:].sum(axis=1) - fz[0, 2:].sum()], axis=1) / G
    n = payload_kg.size
    return DriveInputs(t=t, vx=np.full((n, t.size), MAN.speed), fz=np.repeat(fz[:, :, None], t.size, axis=2),
                       m_add=m_add)


def test_all_k_zero_is_the_thesis_model_bit_for_bit():
    inputs = _inputs(np.array([0.0, 12000.0, 24000.0]))
    a = simulate_abstract(AbstractParams(), MAN, inputs=inputs)
    b = simulate_abstract(AbstractParams(k11=0.0, k23=-0.0), MAN, inputs=inputs,
                          per_sample={"k12": np.zeros(3)})
    for v in VARS:
        assert np.array_equal(a[v].values, b[v].values), v


def test_k_gives_the_coefficient_of_the_formula_at_each_samples_static_load():
    payload = np.array([0.0, 12000.0, 24000.0])
    inputs = _inputs(payload)
    k = {"k11": -0.3, "k12": -0.12, "k21": -0.05, "k22": 0.02, "k23": -0.08}
    with_k = simulate_abstract(AbstractParams(**k), MAN, inputs=inputs)
    # the same model with per-sample coefficients from the formula, F_z,0 the zero-payload loads
    fz = inputs.fz[:, :, 0]
    ratio = fz / fz[:1]
    base = AbstractParams()
    coeffs = {f"Ccy{a}": getattr(base, f"Ccy{a}") * (1 + k[f"k{a}"] * (ratio[:, j] - 1))
              for j, a in enumerate(("11", "12", "21", "22", "23"))}
    explicit = simulate_abstract(base, MAN, inputs=inputs, per_sample=coeffs)
    for v in VARS:
        np.testing.assert_allclose(with_k[v].values, explicit[v].values, rtol=1e-12, atol=1e-15, err_msg=v)
    # at zero payload the ratio is 1: k changes nothing there
    plain = simulate_abstract(base, MAN, inputs=inputs)
    assert np.array_equal(with_k["yaw_rate1"].values[0], plain["yaw_rate1"].values[0])
    assert not np.allclose(with_k["yaw_rate1"].values[2], plain["yaw_rate1"].values[2])


def test_static_loads_path_and_the_single_sample_rhs_agree_with_the_batch():
    from scipy.integrate import solve_ivp

    from bayesval.vehicles.single_track import make_rhs

    params = AbstractParams(k12=-0.2, k23=-0.1)
    m2 = params.m2 + 20000.0
    run = simulate_abstract(params, MAN, n_samples=1, per_sample={"m2": np.array([m2])})
    loads = static_axle_loads(params, per_sample={"m2": np.array([m2])})[0]
    # make_rhs takes the zero-payload loads of the parameters it is given: pass it the coefficients the
    # batch uses (load ratio against the base parameters' zero-payload loads) with k = 0
    ratio = loads / static_axle_loads(params)[0]
    eff = {f"Ccy{a}": getattr(params, f"Ccy{a}") * (1 + getattr(params, f"k{a}") * (ratio[j] - 1))
           for j, a in enumerate(("11", "12", "21", "22", "23"))}
    f = make_rhs(params.with_overrides(m2=m2, **eff, k12=0.0, k23=0.0), MAN, fz=loads)
    t = MAN.time_grid(0.01)
    sol = solve_ivp(f, (0, MAN.duration), np.zeros(7), t_eval=t, rtol=1e-9, atol=1e-12, method="DOP853")
    np.testing.assert_allclose(run["yaw_rate1"].values[0], sol.y[4], atol=2e-6)


def test_a_k_that_makes_a_coefficient_non_positive_is_named_with_its_value_and_bound():
    inputs = _inputs(np.array([0.0, 24000.0]))
    ratio = inputs.fz[1, 4, 0] / inputs.fz[0, 4, 0]
    with pytest.raises(ParameterError) as err:
        simulate_abstract(AbstractParams(k23=-0.5), MAN, inputs=inputs)
    e = err.value
    assert e.field == "k23" and e.value == -0.5
    assert f"{1 / (1 - ratio):.4g}" in e.reason and "sample 1" in e.reason
    with pytest.raises(ParameterError) as err:
        simulate_abstract(AbstractParams(), MAN, inputs=inputs, per_sample={"k21": np.array([0.0, np.nan])})
    assert err.value.field == "k21[1]"


def test_k_is_a_finite_number_of_either_sign():
    assert AbstractParams(k11=-2.0).k11 == -2.0 and AbstractParams(k11=3.0).k11 == 3.0
    for bad in (float("nan"), "x", True):
        with pytest.raises(ParameterError) as err:
            AbstractParams(k22=bad)
        assert err.value.field == "k22"


STUDY = """
name = "s"
seed = 1
samples = 4
[vehicle]
Ccy11 = 5.0
k23 = -0.05
[[test_cases]]
name = "TC1"
[[test_cases]]
name = "TC2"
factors = {{ Ccy11 = 2.0, k23 = 3.0 }}
[[test_cases]]
name = "TC3"
overrides = {{ k11 = -0.1 }}
factors = {{ Ccy12 = 0.5 }}
{extra}
[uncertain.payload_fraction]
distribution = "uniform"
[metrics]
peak_yaw_rate_tractor = {{ epsilon = 0.06 }}
"""


def test_test_cases_take_factors_of_the_vehicle_values_and_k_like_any_parameter():
    study = loads_study(STUDY.format(extra=""))
    tcs = study.test_case_params()
    base = study.abstract_params()
    assert base.Ccy11 == 5.0 and base.k23 == -0.05
    assert tcs["TC1"] == base  # neither overrides nor factors: the [vehicle] model itself
    assert tcs["TC2"].Ccy11 == 10.0 and tcs["TC2"].k23 == pytest.approx(-0.15)
    assert tcs["TC3"].k11 == -0.1 and tcs["TC3"].Ccy12 == pytest.approx(0.5 * base.Ccy12)


@pytest.mark.parametrize(("extra", "field", "needle"), [
    ('[[test_cases]]\nname = "TC4"\nfactors = { Cyy11 = 2.0 }', "test_cases[3].factors.Cyy11", "unknown"),
    ('[[test_cases]]\nname = "TC4"\nfactors = { Ccy11 = -1.0 }', "test_cases[3].factors.Ccy11", "> 0"),
    ('[[test_cases]]\nname = "TC4"\noverrides = { Ccy11 = 1.0 }\nfactors = { Ccy11 = 2.0 }',
     "test_cases[3].factors.Ccy11", "also given in overrides"),
])
def test_bad_factors_are_named_with_their_line(extra, field, needle):
    with pytest.raises(StudyConfigError) as err:
        loads_study(STUDY.format(extra=extra), source="s.toml")
    assert err.value.field == field and needle in err.value.reason and "line" in str(err.value)
