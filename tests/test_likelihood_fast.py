"""The fast log-likelihoods (``Family.loglike_function``) equal the reference ``Family.loglike``.

For every family: random θ and nuisance arrays of several shapes, spanning valid and invalid
regions (negative scales, Beta σ² ≥ μ(1 − μ), Pareto m > min y, triangular c outside [0, 1], …),
in both parameterisations: the same values (rtol 1e-9) and −inf in exactly the same places.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from bayesval.errors import ParameterError
from bayesval.likelihood.base import Family
from bayesval.likelihood.families import FAMILIES

N = 400


def _data(family, rng: np.random.Generator) -> np.ndarray:
    """Data inside the family's support, shaped like relative differences."""
    lo, hi, _, _ = family.data_support
    if family.name == "vonmises":
        return rng.normal(0.3, 0.4, N)
    if (lo, hi) == (0.0, 1.0):
        return stats.beta(2.0, 7.0).rvs(N, random_state=rng)
    if lo == 0.0:
        return stats.gamma(3.0, scale=0.05).rvs(N, random_state=rng)
    return stats.skewnorm(3.0, loc=0.1, scale=0.08).rvs(N, random_state=rng)


def _spread(centre: float, size, rng, negative: float = 0.1) -> np.ndarray:
    """Values around a positive ``centre`` over two decades, a fraction of them ≤ 0 (invalid)."""
    v = centre * np.exp(rng.uniform(-2.3, 2.3, size))
    return np.where(rng.random(size) < negative, -rng.random(size) * centre, v)


def _arguments(family, y, rng, shape_theta, shape_nuis):
    """θ across (and beyond) the data's range and nuisance values from (and beyond) the priors."""
    lo, hi = float(np.min(y)), float(np.max(y))
    width = hi - lo
    theta = rng.uniform(lo - 0.6 * width, hi + 0.6 * width, shape_theta)
    if family.name == "triang":
        theta = rng.uniform(-0.3, 1.3, shape_theta)
    nuisance = {}
    for name, prior in family.nuisance_priors(y).items():
        if prior.kind == "halfnormal":
            nuisance[name] = _spread(prior.scale * 0.05, shape_nuis, rng)
        else:
            span = prior.upper - prior.lower
            nuisance[name] = rng.uniform(prior.lower - 0.1 * span, prior.upper + 0.1 * span, shape_nuis)
    if family.name == "pareto":                       # m on both sides of min y, θ on both sides of m
        nuisance["m"] = lo * rng.uniform(0.5, 1.2, shape_nuis)
        theta = rng.uniform(0.2 * lo, 3 * hi, shape_theta)
    if family.name == "uniform":
        nuisance["width"] = rng.uniform(0.5 * width, 3.0 * width, shape_nuis)
    return theta, nuisance


SHAPES = [((11,), (11,)), ((4, 6), (4, 1)), ((), (9,)), ((5, 1), (1, 3))]


def _assert_same(fast, ref, where):
    assert fast.shape == ref.shape, where
    assert np.array_equal(np.isneginf(fast), np.isneginf(ref)), where
    assert np.all(np.isfinite(fast) | np.isneginf(fast)), where
    ok = np.isfinite(ref)
    np.testing.assert_allclose(fast[ok], ref[ok], rtol=1e-9, atol=0, err_msg=where)


@pytest.mark.parametrize("name", list(FAMILIES))
@pytest.mark.parametrize("parameterisation", ["location", "mean"])
def test_fast_loglike_equals_reference(name, parameterisation):
    family = FAMILIES[name]
    rng = np.random.default_rng(abs(hash((name, parameterisation))) % 2**32)
    y = _data(family, rng)
    constants = family.constants(y)
    if name == "cauchy" and parameterisation == "mean":
        with pytest.raises(ParameterError):
            family.loglike_function(y, constants, parameterisation)(0.1, {"beta": 0.1})
        return
    fast = family.loglike_function(y, constants, parameterisation)
    n_finite = 0
    for shape_theta, shape_nuis in SHAPES:
        theta, nuisance = _arguments(family, y, rng, shape_theta, shape_nuis)
        ref = family.loglike(y, theta, nuisance, constants, parameterisation)
        _assert_same(fast(theta, nuisance), ref, f"{name}/{parameterisation} {shape_theta}×{shape_nuis}")
        n_finite += int(np.isfinite(ref).sum())
    assert n_finite > 0, "no valid parameter value was compared"


@pytest.mark.parametrize("name", ["beta", "pareto", "triang", "laplace_asymmetric", "laplace", "norm"])
def test_fast_loglike_at_the_mle_matches_the_fit(name):
    """At the ML fit's parameters the prepared statistics reproduce the fit's Σ log pdf."""
    family = FAMILIES[name]
    rng = np.random.default_rng(7)
    y = _data(family, rng)
    fit = family.fit(y)
    d = family._prepare(y, family.constants(y))
    params = {k: np.asarray(v) for k, v in fit.params.items()}
    if "loc" not in family._loglike_native.__code__.co_varnames:
        params.pop("loc", None)
    if "scale" not in family._loglike_native.__code__.co_varnames:
        params.pop("scale", None)
    assert float(family._loglike_native(d, **params)) == pytest.approx(fit.loglik, rel=1e-10)


def test_pareto_minimum_above_the_smallest_datum_is_impossible():
    family = FAMILIES["pareto"]
    y = np.array([1.0, 2.0, 3.0])
    f = family.loglike_function(y)
    out = f(np.array([2.0, 2.0, 2.0]), {"m": np.array([0.5, 1.0, 1.0 + 1e-12])})
    assert np.isfinite(out[:2]).all() and out[2] == -np.inf


def test_triang_at_the_edges_of_the_mode():
    """c = 0 and c = 1 are valid (densities 2(1 − x) and 2x); c outside [0, 1] is not."""
    y = np.array([0.1, 0.4, 0.8])
    f = FAMILIES["triang"].loglike_function(y)
    out = f(np.array([0.0, 1.0, -1e-9, 1 + 1e-9]))
    expected = [np.sum(np.log(2 * (1 - y))), np.sum(np.log(2 * y))]
    np.testing.assert_allclose(out[:2], expected, rtol=1e-12)
    assert np.all(out[2:] == -np.inf)


def test_data_on_the_support_boundary_fall_back_to_the_reference():
    """Beta data with a 0 cannot use Σ log y; the closure over ``loglike`` is used instead."""
    family = FAMILIES["beta"]
    y = np.array([0.0, 0.2, 0.3, 0.5])
    f = family.loglike_function(y)
    theta = np.linspace(0.05, 0.9, 7)
    np.testing.assert_array_equal(f(theta), family.loglike(y, theta))


def test_default_loglike_function_is_the_reference():
    family = FAMILIES["skewnorm"]
    y = _data(family, np.random.default_rng(3))
    f = Family.loglike_function(family, y)
    theta, nuis = np.linspace(0, 0.2, 5), {"sigma": np.full(5, 0.1), "alpha": np.full(5, 2.0)}
    np.testing.assert_array_equal(f(theta, nuis), family.loglike(y, theta, nuis))


def test_log_ndtr_kernel_matches_scipy_everywhere():
    """The interpolated log Φ (skewnorm, exponnorm) against scipy's log_ndtr over ±60 and the
    table's edges: error < 1e-12·max(|log Φ|, 1)."""
    from scipy import special

    from bayesval.likelihood.families import sum_log_ndtr

    edges = np.array([-40.0, -40 + 1e-12, 9 - 1e-12, 9.0, 0.0, -np.inf, np.inf])
    fast = np.array([sum_log_ndtr(np.array([v]), 0.0, 1.0) for v in edges])
    ref = special.log_ndtr(edges)
    np.testing.assert_array_equal(np.isneginf(fast), np.isneginf(ref))
    ok = np.isfinite(ref)
    np.testing.assert_allclose(fast[ok], ref[ok], rtol=1e-12, atol=1e-12)
    # the whole range through the broadcast path: one datum, many slopes
    u = np.linspace(-60, 60, 200_001)
    ref = special.log_ndtr(u)
    err = np.abs(sum_log_ndtr(np.array([1.0]), 0.0, u) - ref)
    assert np.all(err < 1e-12 * np.maximum(np.abs(ref), 1.0))
    # sums over many data, with and without values beyond the table, and NaN parameters
    y = np.random.default_rng(5).normal(0.0, 1.0, 1000)
    slopes = np.array([0.5, 3.0, 20.0, 60.0, -60.0, np.nan])
    ref = special.log_ndtr((y - 0.3) * slopes[:, None]).sum(axis=-1)
    fast = sum_log_ndtr(y, 0.3, slopes)
    np.testing.assert_allclose(fast[:-1], ref[:-1], rtol=1e-12)
    assert np.isnan(fast[-1])


def test_log1p_square_kernel_matches_numpy_including_overflowing_blocks():
    from bayesval.likelihood.families import sum_log1p_square

    y = np.random.default_rng(9).normal(0.0, 1.0, 1001)
    slopes = np.array([1e-9, 0.3, 3.0, 1e6, 1e150, np.inf, np.nan])
    with np.errstate(all="ignore"):
        ref = np.log1p(((y - 0.2) * slopes[:, None]) ** 2).sum(axis=-1)
    fast = sum_log1p_square(y, 0.2, slopes)
    np.testing.assert_allclose(fast[:5], ref[:5], rtol=1e-12, atol=1e-12)   # one log per 16 terms
    assert fast[5] == np.inf and np.isnan(fast[6])


@pytest.mark.parametrize("prior, frozen", [
    ("uniform(0, 1)", stats.uniform(0.0, 1.0)), ("uniform(1, 100)", stats.uniform(1.0, 99.0)),
    ("halfnormal(0.37)", stats.halfnorm(scale=0.37)), ("halfnormal(2000)", stats.halfnorm(scale=2000.0))])
def test_prior_logpdf_closed_forms_equal_scipy(prior, frozen):
    from bayesval.likelihood.base import Prior

    kind, args = prior.split("(")
    nums = [float(v) for v in args.rstrip(")").split(",")]
    if kind == "uniform":
        p = Prior("uniform", lower=nums[0], upper=nums[1])
    else:
        p = Prior("halfnormal", scale=nums[0])
    x = np.array([-1.0, -1e-300, 0.0, 1e-5, 0.3, 1.0, 2.0, 5.0, 50.0, 100.0, 1e4, np.nan, np.inf, -np.inf])
    np.testing.assert_allclose(p.logpdf(x), frozen.logpdf(x), rtol=1e-13, equal_nan=True)
