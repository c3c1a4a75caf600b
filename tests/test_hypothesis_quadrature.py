"""The per-dataset evidence object, the HDI of a tabulated density, numerical status and knife edges.

Closed forms: y ~ N(θ, σ) with σ known and θ ~ U(0, 1) gives m(θ) = L(ȳ)·exp(−(θ − ȳ)²/(2s²)),
s = σ/√n, so ln p(y) = ln L(ȳ) + ln(√(2π) s) + ln(Φ((1 − ȳ)/s) − Φ(−ȳ/s)), and the HDI and Bayes
factor of the truncated normal (test_hypothesis_closed_form.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import optimize, stats
from test_hypothesis_closed_form import SIGMA, KnownSigmaNormal, closed_form, closed_form_hdi, data

from bayesval.errors import ParameterError
from bayesval.hypothesis import DatasetEvidence, model_comparison, model_comparison_scan, parameter_estimation
from bayesval.hypothesis.hdi import highest_density_region, shortest_interval
from bayesval.hypothesis.model_comparison import index_mixing

N = 1000
S = SIGMA / math.sqrt(N)
DEMO = np.load(__import__("pathlib").Path(__file__).parent / "data" / "demo_d.npz")


def test_one_evidence_object_serves_pe_mc_and_the_scan():
    fam = KnownSigmaNormal(SIGMA)
    y = data(0.058, SIGMA, N)
    ev = DatasetEvidence(y, fam)
    scan = model_comparison_scan(y, fam, [0.03, 0.06, 0.09], evidence=ev)
    n_after_scan = ev.n_evaluations
    pe = parameter_estimation(y, fam, 0.06, random_seed=1, evidence=ev)
    mc = model_comparison(y, fam, 0.06, evidence=ev)
    # PE and MC at an ε of the scan reuse its integrals: the same numbers, no new H0/H1 integrals
    assert mc.log10_bf01 == scan[1].log10_bf01
    assert pe.p_h0 == pytest.approx(math.exp(ev.split(0.06).log_p_h0), rel=1e-15)
    assert pe.evidence is ev and mc.evidence is ev
    assert ev.n_evaluations - n_after_scan < 0.5 * n_after_scan       # only the posterior's own work
    # and each result equals its closed form
    for r in scan:
        assert abs(r.log10_bf01 - closed_form(0.058, S, r.eps)[0]) <= r.log10_bf01_error + 1e-6


def test_total_log_evidence_matches_its_closed_form():
    fam = KnownSigmaNormal(SIGMA)
    for ybar in (0.03, 0.004):                       # interior, and against the bound θ = 0
        y = data(ybar, SIGMA, N)
        ev = DatasetEvidence(y, fam)
        log_l = float(np.sum(stats.norm.logpdf(y, ybar, SIGMA)))
        mass = stats.norm.cdf(1.0, ybar, S) - stats.norm.cdf(0.0, ybar, S)
        expected = log_l + math.log(math.sqrt(2 * math.pi) * S) + math.log(mass)
        assert abs(ev.log_evidence - expected) <= ev.log_evidence_error + 1e-9
        assert ev.log_evidence_error < 1e-3
        split = ev.split(0.02)
        assert np.logaddexp(split.h0.log_value, split.h1.log_value) == pytest.approx(
            ev.log_evidence, abs=split.h0.error + split.h1.error + ev.log_evidence_error)


def test_an_evidence_object_of_other_data_or_family_is_refused():
    fam = KnownSigmaNormal(SIGMA)
    y = data(0.03, SIGMA, 200)
    ev = DatasetEvidence(y, fam)
    with pytest.raises(ParameterError, match="evidence"):
        model_comparison(y[:-1], fam, 0.06, evidence=ev)
    with pytest.raises(ParameterError, match="evidence"):
        parameter_estimation(y, "norm", 0.06, evidence=ev)
    with pytest.raises(ParameterError, match="interval"):
        ev.integral(0.5, 0.2)


def test_two_evidence_objects_share_nothing():
    """No hidden module-level cache: a second object on the same data integrates again."""
    fam = KnownSigmaNormal(SIGMA)
    y = data(0.03, SIGMA, 200)
    a, b = DatasetEvidence(y, fam), DatasetEvidence(y, fam)
    a.split(0.06)
    assert a.n_evaluations > 0 and b.n_evaluations == 0
    b.split(0.06)
    assert b.n_evaluations > 0


def _mixture():
    """0.7·N(0, 1) + 0.3·N(4, 0.5): two modes, a valley of low density between them."""
    w, m, s = np.array([0.7, 0.3]), np.array([0.0, 4.0]), np.array([1.0, 0.5])
    pdf = lambda x: np.sum(w * stats.norm.pdf(np.asarray(x)[..., None], m, s), axis=-1)  # noqa: E731
    cdf = lambda x: np.sum(w * stats.norm.cdf(np.asarray(x)[..., None], m, s), axis=-1)  # noqa: E731
    return pdf, cdf


def test_shortest_interval_and_region_of_a_bimodal_density():
    pdf, cdf = _mixture()
    x = np.linspace(-8.0, 9.0, 200_001)
    for prob in (0.8, 0.95):
        # independent: the shortest interval minimises U(L) − L with U from the mixture's CDF
        def width(lo, prob=prob):
            return optimize.brentq(lambda u: cdf(u) - cdf(lo) - prob, lo, 20.0) - lo

        top = optimize.brentq(lambda v, prob=prob: cdf(v) - (1.0 - prob), -6.0, 9.0) - 1e-9
        lo = optimize.minimize_scalar(width, bounds=(-6.0, top), method="bounded", options={"xatol": 1e-10}).x
        hi = lo + width(lo)
        got = shortest_interval(x, cdf(x), prob)
        assert got == pytest.approx((lo, hi), abs=2e-4)
        # the region {p ≥ c}: its level from the mass condition, its ends the crossings of p = c
        region = highest_density_region(x, pdf(x), cdf(x), prob)

        def mass(c, prob=prob):
            inside = pdf(x) >= c
            return np.trapezoid(np.where(inside, pdf(x), 0.0), x) - prob

        c = optimize.brentq(mass, 1e-6, 0.2)
        crossings = x[1:][np.diff((pdf(x) >= c).astype(int)) != 0]
        assert len(region) == len(crossings) // 2 == 2
        assert np.ravel(region) == pytest.approx(crossings, abs=2e-4)


def test_region_of_a_unimodal_density_is_its_shortest_interval():
    x = np.linspace(0.0, 30.0, 100_001)
    d = stats.gamma(3.0)
    region = highest_density_region(x, d.pdf(x), d.cdf(x), 0.95)
    assert len(region) == 1
    assert region[0] == pytest.approx(shortest_interval(x, d.cdf(x), 0.95), abs=1e-3)


def _ybar_with_log10_bf01(target: float, eps: float) -> float:
    return optimize.brentq(lambda m: closed_form(m, S, eps)[0] - target, eps - 10 * S, eps + 10 * S,
                           xtol=1e-14)


def test_a_bayes_factor_on_the_threshold_is_a_numerical_failure_not_a_decision():
    """κ = 0.9 exactly (B01 = 9 with p(H0) = ½): any error estimate could move it either way."""
    fam = KnownSigmaNormal(SIGMA)
    ybar = _ybar_with_log10_bf01(math.log10(9.0), 0.06)
    r = model_comparison(data(ybar, SIGMA, N), fam, 0.06)
    assert r.numerical == "failed" and r.decision == "inconclusive"
    assert "could move κ across the threshold" in r.numerical_reason
    assert any(w.startswith("numerical failure") for w in r.warnings)
    assert r.confidence_range[0] < 0.9 < r.confidence_range[1]
    # a little further from the threshold the same data decide
    ybar = _ybar_with_log10_bf01(math.log10(9.0) + 0.05, 0.06)
    r = model_comparison(data(ybar, SIGMA, N), fam, 0.06)
    assert r.numerical == "ok" and r.decision == "valid" and not r.warnings


def test_an_hdi_bound_on_eps_is_a_numerical_failure_and_a_knife_edge():
    fam = KnownSigmaNormal(SIGMA)
    ybar = 0.03
    hi = closed_form_hdi(ybar, S, 0.95)[1]
    r = parameter_estimation(data(ybar, SIGMA, N), fam, hi, random_seed=0)
    assert r.numerical == "failed" and r.decision == "inconclusive"
    assert r.knife_edge and "within the error estimate" in r.knife_edge_reason
    r = parameter_estimation(data(ybar, SIGMA, N), fam, hi + 50 * max(r.hdi_mcse), random_seed=0)
    assert r.numerical == "ok" and r.decision == "valid" and not r.knife_edge


def test_strong_evidence_with_a_small_error_is_decided_without_warnings():
    """TC1 peak lateral acceleration, asymmetric Laplace (log10 B01 ≈ 690): the error estimate cannot
    move κ, so there is no warning and no failed diagnostic."""
    y = DEMO["TC1/peak_lat_acc_tractor"]
    r = model_comparison(y, "laplace_asymmetric", 0.03)
    assert r.log10_bf01 > 600 and r.decision == "valid" and r.numerical == "ok"
    assert r.diagnostics.passed and not r.warnings


def test_multimodal_offtracking_is_flagged_as_a_knife_edge():
    """TC1 off-tracking under the asymmetric Laplace: several modes near ε = 0.06; the shortest 95 %
    interval reaches below ε, an interval of the same mass almost as short lies wholly above it."""
    y = DEMO["TC1/peak_low_speed_offtracking"]
    r = parameter_estimation(y, "laplace_asymmetric", 0.06, random_seed=0)
    assert r.multimodal and len(r.hdi_region) > 1 and len(r.modes) > 1
    assert r.hdi[0] < 0.06 < r.hdi[1] and r.decision == "inconclusive" and r.numerical == "ok"
    assert r.knife_edge and "wholly above ε" in r.knife_edge_reason
    assert any(w.startswith("knife edge") for w in r.warnings)
    # the region holds the same mass in less length than the shortest single interval
    assert sum(b - a for a, b in r.hdi_region) < r.hdi[1] - r.hdi[0]


def test_a_log_likelihood_no_density_can_reach_is_a_numerical_failure():
    """A log-density that cancels catastrophically (exponnorm's former false maxima) gives values
    above the 745 nats per observation any float64 density is limited to: never a decision."""
    class Garbage(KnownSigmaNormal):
        name = "test_norm_with_false_maxima"

        def loglike_function(self, y, constants=None, parameterisation="location"):
            base = super().loglike_function(y, constants, parameterisation)
            return lambda theta, nuisance=None: base(theta) + 1e300 * np.exp(-((theta - 0.2) / 1e-3) ** 2)

    y = data(0.03, SIGMA, 300)
    mc = model_comparison(y, Garbage(SIGMA), 0.06)
    assert mc.numerical == "failed" and mc.decision == "inconclusive"
    assert "float64 density" in mc.numerical_reason
    pe = parameter_estimation(y, Garbage(SIGMA), 0.06, random_seed=0)
    assert pe.numerical == "failed" and pe.decision == "inconclusive"


def test_results_serialise_their_new_fields():
    fam = KnownSigmaNormal(SIGMA)
    y = data(0.03, SIGMA, 300)
    pe = parameter_estimation(y, fam, 0.06, random_seed=0).to_dict()
    mc = model_comparison(y, fam, 0.06).to_dict()
    for key in ("hdi_region", "region_decision", "multimodal", "modes", "knife_edge", "knife_edge_reason",
                "numerical", "numerical_reason", "notes", "p_h0_error"):
        assert key in pe
    for key in ("numerical", "numerical_reason", "notes", "confidence_range", "log_evidence",
                "log_evidence_error"):
        assert key in mc
    assert pe["numerical"] == mc["numerical"] == "ok"
    assert isinstance(pe["hdi_region"][0], list)


def test_model_index_mixing_counts_changes_of_model():
    tune = np.array([[0, 1, 1, 0], [1, 1, 1, 1]])
    draws = np.array([[0, 0, 1, 1, 0], [1, 1, 1, 1, 1]])
    switches, rhat = index_mixing(tune, draws)
    assert switches == 4                                # chain 0: two in tuning, two in the draws
    assert rhat > 1.01                                  # one chain never left M1
    stuck = np.ones((4, 50), dtype=int)
    assert index_mixing(None, stuck) == (0, pytest.approx(float("nan"), nan_ok=True))


def test_rounding_error_is_weighted_by_each_nodes_share():
    """TC3 trailer lateral acceleration, gumbel_r: a far-tail node holds a log m of order −10¹⁴
    (ROUNDING·|log m|·√n of 55 nats once made the whole estimate); it carries none of the integral.
    Independent: the bound log(1 + Σ share·(e^δ − 1)) with each node's Kronrod share, in logs."""
    from scipy import special

    from bayesval.hypothesis.quadrature.panels import ROUNDING
    from bayesval.hypothesis.quadrature.rules import KRONROD_WEIGHTS

    y = DEMO["TC3/peak_lat_acc_trailer"]
    ev = DatasetEvidence(y, "gumbel_r")
    total = ev.total()
    p = ev.panels
    delta = ROUNDING * np.abs(p.v) * math.sqrt(y.size)
    assert np.nanmax(np.where(np.isfinite(p.v), delta, np.nan)) > 1.0       # the far-tail node
    half = 0.5 * (p.edges[:, 1] - p.edges[:, 0])
    log_share = p.v + np.log(KRONROD_WEIGHTS * half[:, None]) - total.log_value
    ok = np.isfinite(log_share)
    expected = np.logaddexp(0.0, special.logsumexp(log_share[ok] + np.log(np.expm1(delta[ok]))))
    assert total.rounding_error == pytest.approx(expected, rel=1e-6)
    assert total.rounding_error < 1e-8
    # a node carrying a share s of the integral with δ = 100 nats: ≈ 100 + ln s, not capped at 50
    i, k = np.unravel_index(np.nanargmax(np.where(ok, log_share, np.nan)), p.v.shape)
    v = p.v.copy()
    p.v[i, k] = 100.0 / (ROUNDING * math.sqrt(y.size))
    try:
        big = p.rounding(p.within(0.0, 1.0), total.log_value)
    finally:
        p.v = v
    assert big > 100.0 + log_share[i, k] - 1.0
