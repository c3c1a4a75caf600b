"""The 24 likelihood families: NumPy log-likelihood against PyMC's logp, the location and mean
parameterisations, maximum-likelihood recovery within the sampling error, and boundary errors."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from bayesval.errors import ParameterError
from bayesval.likelihood.families import FAMILIES, get_family

# family -> (true native scipy parameters of the synthetic data, test points (θ_location, nuisance))
CASES: dict[str, tuple[dict, list[tuple[float, dict]]]] = {
    "uniform": ({"loc": 0.1, "scale": 0.4}, [(0.3, {"width": 0.5}), (0.32, {"width": 0.6})]),
    "norm": ({"loc": 0.3, "scale": 0.1}, [(0.25, {}), (0.3, {})]),
    "truncnorm": ({"a": -0.2 / 0.15, "b": 0.8 / 0.15, "loc": 0.2, "scale": 0.15},
                  [(0.2, {"sigma": 0.15}), (0.1, {"sigma": 0.2})]),
    "halfnorm": ({"loc": 0.0, "scale": 0.1}, [(0.08, {}), (0.1, {})]),
    "skewnorm": ({"a": 4.0, "loc": 0.05, "scale": 0.1},
                 [(0.05, {"sigma": 0.1, "alpha": 4.0}), (0.1, {"sigma": 0.08, "alpha": 2.0})]),
    "beta": ({"a": 2.0, "b": 8.0, "loc": 0.0, "scale": 1.0}, [(0.2, {}), (0.25, {})]),
    "expon": ({"loc": 0.0, "scale": 0.1}, [(0.1, {}), (0.12, {})]),
    "laplace": ({"loc": 0.3, "scale": 0.05}, [(0.3, {"b": 0.05}), (0.31, {"b": 0.07})]),
    "laplace_asymmetric": ({"kappa": 0.5, "loc": 0.05, "scale": 0.02},
                           [(0.05, {"b": 50.0, "kappa": 0.5}), (0.07, {"b": 30.0, "kappa": 1.5})]),
    "t": ({"df": 5.0, "loc": 0.3, "scale": 0.05},
          [(0.3, {"sigma": 0.05, "nu": 5.0}), (0.28, {"sigma": 0.06, "nu": 2.5})]),
    "cauchy": ({"loc": 0.3, "scale": 0.05}, [(0.3, {"beta": 0.05}), (0.25, {"beta": 0.1})]),
    "gamma": ({"a": 3.0, "loc": 0.0, "scale": 0.05}, [(0.15, {"a": 3.0}), (0.2, {"a": 2.0})]),
    "invgamma": ({"a": 4.0, "loc": 0.0, "scale": 0.5}, [(0.17, {"a": 4.0}), (0.2, {"a": 3.0})]),
    "weibull_min": ({"c": 1.8, "loc": 0.0, "scale": 0.2}, [(0.18, {"c": 1.8}), (0.2, {"c": 2.5})]),
    "lognorm": ({"s": 0.5, "loc": 0.0, "scale": 0.1}, [(0.11, {"s": 0.5}), (0.13, {"s": 0.4})]),
    "chi2": ({"df": 0.5, "loc": 0.0, "scale": 1.0}, [(0.5, {}), (0.6, {})]),
    "wald": ({"loc": 0.0, "scale": 0.2}, [(0.2, {}), (0.25, {})]),
    "pareto": ({"b": 3.0, "loc": 0.0, "scale": 0.05}, [(0.075, {"m": 0.049}), (0.09, {"m": 0.04})]),
    "exponnorm": ({"K": 2.0, "loc": 0.1, "scale": 0.03},
                  [(0.1, {"sigma": 0.03, "nu": 0.06}), (0.12, {"sigma": 0.04, "nu": 0.03})]),
    "vonmises": ({"kappa": 50.0, "loc": 0.3, "scale": 1.0},
                 [(0.3, {"kappa": 50.0}), (0.32, {"kappa": 30.0})]),
    "triang": ({"c": 0.3, "loc": 0.0, "scale": 1.0}, [(0.3, {}), (0.5, {})]),
    "gumbel_r": ({"loc": 0.2, "scale": 0.05}, [(0.2, {"beta": 0.05}), (0.22, {"beta": 0.04})]),
    "rice": ({"b": 3.0, "loc": 0.0, "scale": 0.05}, [(0.15, {"sigma": 0.05}), (0.1, {"sigma": 0.07})]),
    "logistic": ({"loc": 0.3, "scale": 0.05}, [(0.3, {"s": 0.05}), (0.28, {"s": 0.06})]),
}


def synthetic(name: str, n: int = 2000, seed: int = 20261214) -> np.ndarray:
    """n draws from the true distribution of ``CASES[name]`` (deterministic)."""
    fam = FAMILIES[name]
    return fam.scipy_dist(**CASES[name][0]).rvs(size=n, random_state=np.random.default_rng(seed))


def pymc_total_logps(fam, y, points, constants) -> list[float]:
    """Σ logp of ``y`` under the PyMC counterpart, one entry per (θ, nuisance, parameterisation)
    point; one model and one compilation per family."""
    import pymc as pm

    with pm.Model() as model:
        for i, (theta, nuisance, parameterisation) in enumerate(points):
            fam.pymc_dist(f"y{i}", theta, nuisance, constants, parameterisation, observed=y)
    return [float(v.sum()) for v in model.compile_logp(sum=False, mode="FAST_COMPILE")({})]


def test_registry_holds_the_24_families_of_appendix_a1():
    assert list(FAMILIES) == list(CASES)
    assert len(FAMILIES) == 24
    for name, fam in FAMILIES.items():
        assert fam.name == name and fam.scipy_dist is getattr(stats, name)


def test_unknown_family_error_lists_the_known_names():
    with pytest.raises(ParameterError) as info:
        get_family("gaussian")
    assert info.value.field == "family" and "beta" in str(info.value) and "gaussian" in str(info.value)


THESIS_FAMILIES = ["beta", "norm", "skewnorm", "laplace_asymmetric", "pareto", "triang", "t"]


@pytest.mark.parametrize("name", [pytest.param(n, marks=() if n in THESIS_FAMILIES else pytest.mark.slow)
                                  for n in CASES])
def test_loglike_matches_pymc_logp_in_both_parameterisations(name):
    fam = FAMILIES[name]
    y = synthetic(name, n=200)
    constants = fam.constants(y)
    assert set(fam.nuisance_priors(y)) == set(CASES[name][1][0][1])
    points, expected = [], []
    for theta_loc, nuisance in CASES[name][1]:
        ll = float(fam.loglike(y, theta_loc, nuisance, constants, "location"))
        assert np.isfinite(ll)
        points.append((theta_loc, nuisance, "location"))
        expected.append(ll)
        if name == "cauchy":
            continue
        # the same distribution, addressed by its expected value
        theta_mean = float(fam.mean(theta_loc, nuisance, constants, "location"))
        assert float(fam.loglike(y, theta_mean, nuisance, constants, "mean")) == pytest.approx(ll, rel=1e-9)
        points.append((theta_mean, nuisance, "mean"))
        expected.append(ll)
    got = pymc_total_logps(fam, y, points, constants)
    np.testing.assert_allclose(got, expected, rtol=1e-8, atol=1e-7)


@pytest.mark.parametrize("name", [n for n in CASES if n != "cauchy"])
def test_mean_parameterisation_returns_theta(name):
    fam = FAMILIES[name]
    y = synthetic(name, n=200)
    constants = fam.constants(y)
    theta_loc, nuisance = CASES[name][1][0]
    theta = float(fam.mean(theta_loc, nuisance, constants, "location"))
    thetas = theta * np.array([0.97, 1.0, 1.02])
    got = fam.mean(thetas, nuisance, constants, "mean")
    np.testing.assert_allclose(got, thetas, rtol=1e-9)


def test_cauchy_has_no_mean_parameterisation():
    fam = FAMILIES["cauchy"]
    with pytest.raises(ParameterError, match="no mean"):
        fam.native(0.3, {"beta": 0.05}, {}, "mean")


def test_location_parameters_follow_the_thesis_definitions():
    y = synthetic("beta", n=500)
    beta = FAMILIES["beta"]
    sigma = beta.constants(y)["sigma"]
    assert sigma == pytest.approx(np.std(y))
    kw = beta.native(0.2, {}, beta.constants(y))
    kappa = 0.2 * 0.8 / sigma**2 - 1                                   # Eq. 5.2
    assert kw["a"] == pytest.approx(0.2 * kappa) and kw["b"] == pytest.approx(0.8 * kappa)
    assert stats.beta(kw["a"], kw["b"]).std() == pytest.approx(sigma)
    pareto = FAMILIES["pareto"]
    kw = pareto.native(0.08, {"m": 0.05}, {})
    assert kw["b"] == pytest.approx(0.08 / 0.03)                        # Eq. 5.6
    assert stats.pareto(kw["b"], scale=0.05).mean() == pytest.approx(0.08)
    # asymmetric Laplace: b is a rate, scipy's scale is 1/b; E[y] = μ − (κ − 1/κ)/b (Appendix A.2.1)
    al = FAMILIES["laplace_asymmetric"]
    kw = al.native(0.05, {"b": 40.0, "kappa": 0.6}, {})
    assert kw["scale"] == pytest.approx(1 / 40) and kw["loc"] == pytest.approx(0.05)
    assert al.mean(0.05, {"b": 40.0, "kappa": 0.6}, {}) == pytest.approx(0.05 - (0.6 - 1 / 0.6) / 40)
    tri = FAMILIES["triang"]
    assert tri.mean(0.3, {}, tri.constants(y)) == pytest.approx((0 + 1 + 0.3) / 3)


def test_invalid_combinations_give_minus_infinity():
    y = synthetic("beta", n=300)
    beta = FAMILIES["beta"]
    constants = {"sigma": 0.3}                                          # σ² = 0.09 ≥ μ(1−μ) for μ = 0.05
    ll = beta.loglike(y, np.array([0.05, 0.5]), {}, constants)
    assert ll[0] == -np.inf and np.isfinite(ll[1])
    pareto = FAMILIES["pareto"]
    assert pareto.loglike(synthetic("pareto", 100), 0.04, {"m": 0.045}) == -np.inf  # μ ≤ m


def test_loglike_broadcasts_over_a_grid_of_theta_and_nuisance():
    fam = FAMILIES["laplace_asymmetric"]
    y = synthetic("laplace_asymmetric", n=300)
    theta = np.linspace(0.03, 0.07, 5)[:, None]
    b = np.array([30.0, 50.0, 70.0])[None, :]
    ll = fam.loglike(y, theta, {"b": b, "kappa": 0.5})
    assert ll.shape == (5, 3)
    assert ll[2, 1] == pytest.approx(fam.loglike(y, theta[2, 0], {"b": 50.0, "kappa": 0.5}))


def test_sample_draws_one_row_per_parameter_entry_with_the_right_mean():
    fam = FAMILIES["skewnorm"]
    rng = np.random.default_rng(3)
    draws = fam.sample(np.array([0.1, 0.2]), {"sigma": 0.05, "alpha": 3.0}, {}, 20000, rng, "mean")
    assert draws.shape == (2, 20000)
    np.testing.assert_allclose(draws.mean(axis=1), [0.1, 0.2], atol=4 * 0.05 / np.sqrt(20000) * 2)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["truncnorm", "rice"])
def test_numerically_inverted_mean_has_the_implicit_gradient_in_pymc(name):
    """The bisection + Newton step gives d logp/dθ equal to a finite difference of ``loglike``."""
    import pymc as pm

    fam = FAMILIES[name]
    y = synthetic(name, n=200)
    theta_loc, nuisance = CASES[name][1][0]
    theta0 = float(fam.mean(theta_loc, nuisance, {}, "location"))
    with pm.Model() as model:
        th = pm.Flat("th", initval=theta0)
        fam.pymc_dist("y", th, nuisance, {}, "mean", observed=y)
    dlogp = model.compile_dlogp(vars=[th], mode="FAST_COMPILE")
    h = 1e-6
    fd = (fam.loglike(y, theta0 + h, nuisance, {}, "mean") - fam.loglike(y, theta0 - h, nuisance, {}, "mean"))
    assert float(dlogp({"th": theta0})[0]) == pytest.approx(float(fd) / (2 * h), rel=1e-4)


def test_fit_of_data_outside_the_support_raises_a_parameter_error_naming_the_value():
    y = np.array([0.1, 0.2, -0.05, 0.3])
    with pytest.raises(ParameterError) as info:
        FAMILIES["beta"].fit(y)
    assert info.value.field == "y[2]" and info.value.value == -0.05 and "support" in info.value.reason


# ----- maximum-likelihood recovery within the sampling error (§4.3) ---------------------------


def _recovery(name: str, n_boot: int) -> None:
    """Fit N = 2000 draws; each free parameter lies within 4 standard errors of the truth, the
    standard error estimated by a parametric bootstrap of the estimator (n_boot refits)."""
    fam = FAMILIES[name]
    truth = CASES[name][0]
    est = fam.fit(synthetic(name)).params
    rng = np.random.default_rng(7)
    dist = fam.scipy_dist(**truth)
    boot = [fam.fit(dist.rvs(size=2000, random_state=rng)).params for _ in range(n_boot)]
    for key, true in truth.items():
        se = float(np.std([b[key] for b in boot], ddof=1))
        if se == 0.0:                                   # a parameter the fit holds fixed
            assert est[key] == pytest.approx(true)
            continue
        assert abs(est[key] - true) <= 4 * se, (key, est[key], true, se)


@pytest.mark.parametrize("name", THESIS_FAMILIES)
def test_fit_recovers_the_true_parameters_within_sampling_error(name):
    _recovery(name, n_boot=30)


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in CASES if n not in THESIS_FAMILIES])
def test_fit_of_other_families_recovers_the_truth_within_sampling_error(name):
    _recovery(name, n_boot=20)
