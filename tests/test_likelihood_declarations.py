"""What the families declare: named constraints, the one θ → native mapping in both namespaces,
the prior schemes (thesis Eq. 5.2, 5.3, §5.4.2.1) and the default's deviations, the support
check, and the kinks of the log-likelihood in θ."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats
from test_likelihood_families import CASES, synthetic

from bayesval.errors import ParameterError
from bayesval.likelihood import constraints as C
from bayesval.likelihood.base import Prior
from bayesval.likelihood.families import FAMILIES, get_family
from bayesval.likelihood.namespace import PYTENSOR


# ----- constraints -----------------------------------------------------------------------------
def test_constraints_are_intervals_with_open_infinite_ends():
    x = np.array([-np.inf, -1.0, 0.0, 0.5, 1.0, 2.0, np.inf, np.nan])
    assert C.real.check(x).tolist() == [False, True, True, True, True, True, False, False]
    assert C.positive.check(x).tolist() == [False, False, False, True, True, True, False, False]
    assert C.nonnegative.check(x).tolist() == [False, False, True, True, True, True, False, False]
    assert C.unit_interval.check(x).tolist() == [False, False, True, True, True, False, False, False]
    assert C.open_unit_interval.check(x).tolist() == [False, False, False, True, False, False, False, False]
    assert C.interval(-1, 0.5).check(x).tolist() == [False, True, True, True, False, False, False, False]
    assert C.greater_than_eq(1).check(x).tolist() == [False, False, False, False, True, True, False, False]
    assert str(C.open_unit_interval) == "(0, 1)" and str(C.nonnegative) == "[0, ∞)"
    assert str(C.circular) == f"[{-np.pi:g}, {np.pi:g}]" and str(C.real) == "(−∞, ∞)"
    with pytest.raises(ValueError):
        C.interval(1.0, 0.0)


@pytest.mark.parametrize("name", list(FAMILIES))
def test_every_native_parameter_has_a_declared_constraint(name):
    fam = FAMILIES[name]
    assert isinstance(fam.domain, C.Constraint)
    y = synthetic(name, n=200)
    theta, nuisance = CASES[name][1][0]
    native = fam.native(theta, nuisance, fam.constants(y))
    assert set(native) <= set(fam.arg_constraints)
    for key, value in native.items():
        assert fam.arg_constraints[key].check(value), (key, value)
    assert set(fam.nuisance_priors(y)) == set(fam.nuisance_names)


@pytest.mark.parametrize("name", list(FAMILIES))
def test_the_one_mapping_gives_the_same_native_parameters_in_numpy_and_pytensor(name):
    """``_to_native`` written once: evaluated with PyTensor it equals ``native`` (NumPy)."""
    import pytensor.tensor as pt

    fam = FAMILIES[name]
    y = synthetic(name, n=200)
    constants = fam.constants(y)
    for parameterisation in ("location", "mean"):
        if name == "cauchy" and parameterisation == "mean":
            continue
        theta_loc, nuisance = CASES[name][1][1]
        theta = float(fam.mean(theta_loc, nuisance, constants)) if parameterisation == "mean" else theta_loc
        want = fam.native(theta, nuisance, constants, parameterisation)
        got = fam._to_native(PYTENSOR, pt.as_tensor_variable(np.float64(theta)),
                             {k: pt.as_tensor_variable(np.float64(v)) for k, v in nuisance.items()},
                             {k: np.float64(v) for k, v in constants.items()}, parameterisation)
        assert set(got) == set(want)
        for key in want:
            value = got[key].eval() if hasattr(got[key], "eval") else got[key]
            assert float(value) == pytest.approx(float(want[key]), rel=1e-12), (parameterisation, key)


def test_native_is_nan_exactly_where_a_declared_constraint_fails():
    gamma = FAMILIES["gamma"]
    out = gamma.native(np.array([0.1, -0.1, 0.1]), {"a": np.array([2.0, 2.0, -1.0])}, {})
    assert np.isfinite(out["a"][0]) and np.isnan(out["a"][1:]).all() and np.isnan(out["scale"][1:]).all()
    # a condition beyond the constraints: Pareto needs θ > m even where α = θ/(θ − m) > 0
    pareto = FAMILIES["pareto"]
    out = pareto.native(np.array([-0.5, 0.5]), {"m": 0.1}, {})
    assert np.isnan(out["b"][0]) and out["b"][1] == pytest.approx(0.5 / 0.4)


# ----- prior schemes ---------------------------------------------------------------------------
def test_thesis_scheme_is_eq_5_3_exactly_for_the_asymmetric_laplace():
    y = synthetic("laplace_asymmetric", n=300)
    thesis = get_family("laplace_asymmetric", priors="thesis")
    assert thesis.priors == "thesis"
    assert thesis.nuisance_priors(y) == {"b": Prior("uniform", lower=0.0, upper=5.0),
                                         "kappa": Prior("uniform", lower=0.0, upper=50.0)}
    assert thesis.constants(y) == {}
    default = get_family("laplace_asymmetric")
    assert default.priors == "default"
    priors = default.nuisance_priors(y)
    assert priors["b"] == Prior("halfnormal", scale=20.0 / np.std(y))
    assert priors["kappa"] == Prior("uniform", lower=0.0, upper=50.0)


def test_thesis_scheme_is_eq_5_2_exactly_for_the_beta():
    y = synthetic("beta", n=300)
    for scheme in ("thesis", "default"):
        beta = get_family("beta", priors=scheme)
        assert beta.nuisance_priors(y) == {}
        assert beta.constants(y) == {"sigma": pytest.approx(np.std(y), rel=1e-15)}   # σ = std(d)
    assert get_family("beta", priors="thesis").prior_deviations() == []


@pytest.mark.parametrize("name", list(FAMILIES))
def test_thesis_scheme_priors_are_uniform_and_deviations_say_why(name):
    """§5.4.2.1: the additional parameters have uniform priors; every default that differs is
    listed with the thesis's prior and a reason, and the others coincide."""
    y = synthetic(name, n=300)
    thesis = get_family(name, priors="thesis")
    default = get_family(name)
    thesis_priors, default_priors = thesis.nuisance_priors(y), default.nuisance_priors(y)
    assert set(thesis_priors) == set(default_priors)
    assert all(p.kind == "uniform" and np.isfinite(p.upper) for p in thesis_priors.values())
    deviations = {d["parameter"]: d for d in default.prior_deviations()}
    assert thesis.prior_deviations() == default.prior_deviations()
    for parameter in default_priors:
        if parameter in deviations:
            d = deviations[parameter]
            assert d["default"] != d["thesis"] and d["reason"] and d["thesis_source"]
            assert thesis_priors[parameter] != default_priors[parameter]
        else:
            assert thesis_priors[parameter] == default_priors[parameter]


def test_the_asymmetric_laplace_deviation_is_listed_with_its_reason():
    (dev,) = get_family("laplace_asymmetric").prior_deviations()
    assert dev["parameter"] == "b" and dev["default"] == "HalfNormal(20/sd(y))" and dev["thesis"] == "U(0, 5)"
    assert "rate" in dev["reason"] and dev["thesis_source"] == "Eq. 5.3"


def test_thesis_uniform_of_a_scale_covers_the_default_half_normal():
    """U(0, 4s) for HalfNormal(s): the half-normal's mass beyond 4s is below 1e-4."""
    y = synthetic("skewnorm", n=300)
    s = get_family("skewnorm").nuisance_priors(y)["sigma"].scale
    u = get_family("skewnorm", priors="thesis").nuisance_priors(y)["sigma"]
    assert (u.lower, u.upper) == (0.0, pytest.approx(4 * s)) and s == pytest.approx(5 * np.std(y))
    assert stats.halfnorm(scale=s).sf(u.upper) < 1e-4


def test_get_family_returns_one_instance_per_scheme_and_refuses_unknown_schemes():
    assert get_family("t", priors="thesis") is get_family("t", priors="thesis")
    assert get_family("t") is FAMILIES["t"] and get_family("t", "thesis") is not FAMILIES["t"]
    with pytest.raises(ParameterError) as info:
        get_family("t", priors="jeffreys")
    assert info.value.field == "priors"
    with pytest.raises(ParameterError):
        type(FAMILIES["t"])(priors="flat")


# ----- support ---------------------------------------------------------------------------------
@pytest.mark.parametrize("y, index, value, what", [
    ([0.1, 0.2, -0.05, 0.3], 2, -0.05, "outside the support"),
    ([0.1, 1.2, 0.3, 1.5], 1, 1.2, "outside the support"),
    ([0.1, 0.2, 0.3, np.nan], 3, np.nan, "not a finite number"),
    ([0.0, 0.2, 0.3], 0, 0.0, "outside the support")])
def test_beta_support_check_names_family_index_value_and_support(y, index, value, what):
    beta = FAMILIES["beta"]
    with pytest.raises(ParameterError) as info:
        beta.check_support(y, source="d.csv")
    err = info.value
    assert err.field == f"y[{index}]" and err.source == "d.csv"
    assert err.value == value or (np.isnan(value) and np.isnan(err.value))
    assert what in err.reason and "beta" in err.reason and "(0, 1)" in err.reason
    with pytest.raises(ParameterError) as fit_info:                     # the fit checks first
        beta.fit(np.asarray(y))
    assert fit_info.value.field == f"y[{index}]"


@pytest.mark.parametrize("name, bad", [("gamma", 0.0), ("pareto", -1e-3), ("halfnorm", -0.1),
                                       ("triang", 1.0 + 1e-9), ("vonmises", 4.0), ("norm", np.inf)])
def test_support_check_of_other_families(name, bad):
    fam = FAMILIES[name]
    y = np.array([0.2, 0.3, bad, 0.4])
    with pytest.raises(ParameterError) as info:
        fam.check_support(y)
    assert info.value.field == "y[2]" and name in info.value.reason and str(fam.domain) in info.value.reason
    ok = np.array([0.2, 0.3, 0.4])
    np.testing.assert_array_equal(fam.check_support(ok), ok)


def test_support_edges_that_belong_to_the_domain_pass():
    assert FAMILIES["halfnorm"].check_support([0.0, 0.1]).size == 2        # [0, ∞)
    assert FAMILIES["triang"].check_support([0.0, 1.0]).size == 2          # [0, 1]
    with pytest.raises(ParameterError):
        FAMILIES["expon"].check_support(np.zeros((2, 2)))                  # not 1-D


# ----- kinks -----------------------------------------------------------------------------------
def _one_sided_slopes(f, theta, h=1e-7):
    """(left, right) finite-difference slopes of f at each θ."""
    f0 = f(theta)
    return (f0 - f(theta - h)) / h, (f(theta + h) - f0) / h


@pytest.mark.parametrize("name, nuisance", [("laplace", {"b": 0.05}),
                                            ("laplace_asymmetric", {"b": 40.0, "kappa": 0.6}),
                                            ("triang", {})])
@pytest.mark.parametrize("parameterisation", ["location", "mean"])
def test_loglike_kinks_where_the_family_says_and_is_smooth_between(name, nuisance, parameterisation):
    fam = FAMILIES[name]
    y = np.round(synthetic(name, n=40), 6)
    constants = fam.constants(y)
    kinks = fam.kinks(y, constants, parameterisation, nuisance=nuisance)
    assert kinks.size == np.unique(y).size and np.all(np.diff(kinks) > 0)

    def f(theta):
        return fam.loglike(y, theta, {k: np.full(np.shape(theta), v) for k, v in nuisance.items()},
                           constants, parameterisation)

    inner = kinks[5:-5]
    left, right = _one_sided_slopes(f, inner)
    assert np.all(np.abs(right - left) > 1.0)                           # a slope jump at each kink
    mid = 0.5 * (inner[:-1] + inner[1:])
    left, right = _one_sided_slopes(f, mid)
    np.testing.assert_allclose(left, right, rtol=1e-3, atol=1e-2)       # smooth between kinks


def test_kinks_of_nuisance_dependent_and_smooth_families():
    y = synthetic("uniform", n=100)
    uni = FAMILIES["uniform"]
    lo, hi, w = y.min(), y.max(), 0.5
    np.testing.assert_allclose(uni.kinks(y, nuisance={"width": w}), [hi - w / 2, lo + w / 2])
    ll = uni.loglike(y, np.array([hi - w / 2 - 1e-9, hi - w / 2 + 1e-9, lo + w / 2 + 1e-9]), {"width": w})
    assert ll[0] == -np.inf and np.isfinite(ll[1]) and ll[2] == -np.inf     # the likelihood jumps there
    np.testing.assert_allclose(uni.kinks(y), [(lo + hi) / 2])              # the collapsed marginal's kink
    al = FAMILIES["laplace_asymmetric"]
    assert al.kinks(y, parameterisation="mean").size == 0                  # they move with (b, κ)
    for name in ("norm", "beta", "skewnorm", "pareto", "t", "exponnorm"):
        assert FAMILIES[name].kinks(synthetic(name, n=50)).size == 0


def test_skew_normal_cdf_by_owens_t_equals_scipy():
    fam = get_family("skewnorm")
    x = np.linspace(-0.2, 0.4, 61)[:, None]
    a = np.array([-1e3, -20.0, -3.0, 0.0, 0.7, 5.0, 20.0])[None, :]
    got = fam.cdf(x, a=a, loc=0.05, scale=0.03)
    assert np.allclose(got, stats.skewnorm.cdf(x, a, 0.05, 0.03), rtol=0, atol=1e-10)
    assert np.isnan(fam.cdf(0.0, a=1.0, loc=0.0, scale=-1.0))
