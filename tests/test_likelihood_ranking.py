"""Ranking of likelihood families by SSE (Eq. 4.2), AIC, BIC and KS: the true family wins, the
metrics follow their definitions, bad families are skipped with a reason, ties are flagged."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from bayesval.errors import ParameterError
from bayesval.likelihood.families import FAMILIES
from bayesval.likelihood.ranking import AIC_TIE, rank_families, sse_noise

TRUTH = {
    "beta": stats.beta(2.0, 8.0),
    "norm": stats.norm(0.3, 0.1),
    "skewnorm": stats.skewnorm(4.0, 0.05, 0.1),
    "laplace_asymmetric": stats.laplace_asymmetric(0.5, loc=0.05, scale=0.02),
    "pareto": stats.pareto(3.0, scale=0.05),
    "triang": stats.triang(0.3),
    "t": stats.t(5.0, 0.3, 0.05),
}


def sample(name: str, n: int = 2000, seed: int = 20261214) -> np.ndarray:
    return TRUTH[name].rvs(size=n, random_state=np.random.default_rng(seed))


@pytest.mark.parametrize("name", list(TRUTH))
def test_true_family_ranks_first_by_aic_and_in_the_top_three_by_sse(name):
    ranking = rank_families(sample(name), by="aic")
    assert ranking.best.family == name
    assert name in ranking.order("sse")[:3]


def test_metrics_follow_their_definitions():
    y = sample("beta", n=1000)
    ranking = rank_families(y, families=["beta", "gamma", "norm"], bins=50)
    density, edges = np.histogram(y, bins=50, density=True)
    centres = 0.5 * (edges[1:] + edges[:-1])
    for row in ranking.rows:
        fit = ranking.fits[row.family]
        dist = FAMILIES[row.family].frozen(row.params)
        loglik = float(np.sum(dist.logpdf(y)))
        assert fit.loglik == pytest.approx(loglik)
        assert row.sse == pytest.approx(np.sum((dist.pdf(centres) - density) ** 2) / (50 - fit.n_free))
        assert row.aic == pytest.approx(2 * fit.n_free - 2 * loglik)
        assert row.bic == pytest.approx(fit.n_free * np.log(y.size) - 2 * loglik)
        assert row.ks == pytest.approx(stats.kstest(y, dist.cdf).statistic)
    assert [r.sse for r in ranking.rows] == sorted(r.sse for r in ranking.rows)
    assert ranking.fits["beta"].n_free == 2 and ranking.fits["norm"].n_free == 2


def test_ranking_by_each_metric_orders_rows_ascending():
    y = sample("skewnorm", n=800)
    for by in ("sse", "aic", "bic", "ks"):
        ranking = rank_families(y, by=by)
        values = [getattr(r, by) for r in ranking.ranked]
        assert values == sorted(values)
        assert ranking.best.family == ranking.order(by)[0]


def test_data_outside_a_support_skip_those_families_with_the_reason_and_last():
    y = sample("norm", n=500)
    assert (y < 0).sum() == 0
    y = np.concatenate([y, [-0.02]])                       # one negative relative difference
    ranking = rank_families(y)
    skipped = {r.family: r.skipped for r in ranking.skipped}
    assert {"beta", "pareto", "gamma", "triang", "lognorm", "expon"} <= set(skipped)
    assert "support" in skipped["beta"] and "-0.02" in skipped["beta"]
    assert all(r.sse is None and r.params == {} for r in ranking.skipped)
    n_ok = len(ranking.ranked)
    assert all(r.skipped is None for r in ranking.rows[:n_ok])
    assert all(r.skipped is not None for r in ranking.rows[n_ok:])
    assert ranking.best.family in {"norm", "t", "skewnorm", "vonmises", "exponnorm"}


def test_a_failing_fit_is_skipped_and_never_stops_the_ranking(monkeypatch):
    def broken(y):
        raise RuntimeError("optimizer exploded")

    monkeypatch.setattr(FAMILIES["t"], "_mle", broken)
    ranking = rank_families(sample("t", n=500), families=["t", "norm", "logistic"])
    row = next(r for r in ranking.rows if r.family == "t")
    assert row.skipped is not None and "optimizer exploded" in row.skipped
    assert ranking.rows[-1].family == "t"
    assert {r.family for r in ranking.ranked} == {"norm", "logistic"}


def test_a_fit_over_its_time_budget_is_skipped():
    ranking = rank_families(sample("beta", n=300), families=["beta", "skewnorm"], time_budget=1e-9)
    assert all("time budget" in r.skipped for r in ranking.rows)
    with pytest.raises(ParameterError, match="every family was skipped"):
        _ = ranking.best


def test_results_are_deterministic():
    y = sample("laplace_asymmetric", n=600)
    a, b = rank_families(y), rank_families(y)
    strip = [(r.family, r.sse, r.aic, r.bic, r.ks, r.params, r.skipped) for r in a.rows]
    assert strip == [(r.family, r.sse, r.aic, r.bic, r.ks, r.params, r.skipped) for r in b.rows]


def test_nan_in_the_data_is_a_clear_error():
    y = sample("beta", n=50)
    y[17] = np.nan
    with pytest.raises(ParameterError) as info:
        rank_families(y, source="d.csv:d")
    assert info.value.field == "y[17]" and info.value.source == "d.csv:d"


def test_bad_arguments_are_rejected():
    y = sample("beta", n=50)
    with pytest.raises(ParameterError, match="gaussian"):
        rank_families(y, families=["beta", "gaussian"])
    with pytest.raises(ParameterError, match="by"):
        rank_families(y, by="r2")
    with pytest.raises(ParameterError, match="bins"):
        rank_families(y, bins=1)


def test_near_ties_are_flagged_by_the_documented_rules():
    # beta data: skew normal, gamma and weibull come close to beta (the thesis's caveat, §4.3)
    y = sample("beta", n=1000, seed=5)
    ranking = rank_families(y)
    best_aic = min(r.aic for r in ranking.ranked)
    best_sse = min(r.sse for r in ranking.ranked)
    for r in ranking.ranked:
        assert r.aic_tie == (0 < r.aic - best_aic < AIC_TIE)
        assert r.sse_tie == (0 < r.sse - best_sse < ranking.sse_noise)
    assert any(r.sse_tie or r.aic_tie for r in ranking.ranked)
    top = ranking.best
    assert not top.sse_tie


def test_sse_noise_matches_the_spread_of_the_true_densitys_own_sse():
    """The near-tie scale σ_SSE: over repeated samples, the true density's SSE has mean E0 and
    standard deviation σ_SSE as estimated from each sample's histogram."""
    dist, n, bins = stats.norm(0.3, 0.1), 2000, 100
    rng = np.random.default_rng(11)
    sse, e0, sigma = [], [], []
    for _ in range(300):
        y = dist.rvs(size=n, random_state=rng)
        density, edges = np.histogram(y, bins=bins, density=True)
        centres = 0.5 * (edges[1:] + edges[:-1])
        sse.append(np.sum((dist.pdf(centres) - density) ** 2) / (bins - 2))
        m, s = sse_noise(y, bins)
        e0.append(m)
        sigma.append(s)
    sse, e0, sigma = np.array(sse), np.array(e0), np.array(sigma)
    # the bin width follows each sample's range, so compare in units of each sample's own E0
    assert np.mean(sse / e0) == pytest.approx(1.0, abs=0.05)
    assert np.std(sse / e0) == pytest.approx(np.mean(sigma / e0), rel=0.15)
    assert rank_families(y, families=["norm"]).sse_noise == pytest.approx(sigma[-1])


# ----- degenerate fits -------------------------------------------------------------------------
def _half_normal_data(n: int = 1000, seed: int = 3) -> np.ndarray:
    """Data a skew normal can only fit degenerately: 0.01 + |N(0, 0.02²)|, a half-normal, which is
    the skew normal's α → ∞ limit with location = the sample minimum."""
    return 0.01 + np.abs(np.random.default_rng(seed).normal(0.0, 0.02, n))


def test_a_degenerate_skew_normal_fit_is_flagged_and_not_a_candidate():
    y = _half_normal_data()
    ranking = rank_families(y, families=["skewnorm", "halfnorm", "gamma", "lognorm", "norm"])
    row = next(r for r in ranking.rows if r.family == "skewnorm")
    assert abs(row.params["a"]) > 1e6                                   # the shape ran off
    assert row.params["loc"] == pytest.approx(y.min(), abs=1e-6 * np.ptp(y))
    assert row.is_degenerate and "a = " in row.degenerate and "sample min" in row.degenerate
    assert "skewnorm" not in [r.family for r in ranking.candidates]
    assert [r.family for r in ranking.degenerate] == ["skewnorm"]
    # candidates keep the rank order of the non-degenerate fits; ranked/best are unchanged
    others = [r.family for r in ranking.ranked if r.family != "skewnorm"]
    assert [r.family for r in ranking.candidates] == others
    assert ranking.best is ranking.ranked[0]


def test_a_healthy_skew_normal_fit_is_a_candidate():
    y = sample("skewnorm", n=1000)
    ranking = rank_families(y, families=["skewnorm", "norm", "gamma"])
    row = next(r for r in ranking.rows if r.family == "skewnorm")
    assert row.degenerate is None and ranking.candidates[0].family == "skewnorm"


def test_each_family_declares_its_degenerate_fits():
    """A spread collapsed below 1e-6·sd(y), a shape outside its declared range, θ_l at an extreme;
    the same values one order of magnitude inside the bounds are healthy."""
    y = sample("laplace_asymmetric", n=500)
    sd, mid = float(np.std(y)), float(np.median(y))
    laplace, al = FAMILIES["laplace"], FAMILIES["laplace_asymmetric"]
    assert "a spike" in laplace.degeneracy({"loc": mid, "scale": 1e-7 * sd}, y)
    assert laplace.degeneracy({"loc": mid, "scale": 1e-5 * sd}, y) is None
    assert "kappa" in al.degeneracy({"kappa": 1e-7, "loc": mid, "scale": sd}, y)
    assert al.degeneracy({"kappa": 1e-5, "loc": mid, "scale": sd}, y) is None
    assert "sample max" in al.degeneracy({"kappa": 1.0, "loc": float(y.max()), "scale": sd}, y)
    assert "sample max" in al.degeneracy({"kappa": 1.0, "loc": float(np.sort(y)[-2]), "scale": sd}, y)
    assert al.degeneracy({"kappa": 1.0, "loc": float(np.sort(y)[-3]), "scale": sd}, y) is None
    # θ_l is the family's own location: the uniform's centre and the Pareto's mean are never extremes
    assert FAMILIES["uniform"].degeneracy({"loc": float(y.min()), "scale": float(np.ptp(y))}, y) is None
    # the positive families' θ_l is E[y]; the triangular's is the mode c
    assert FAMILIES["triang"].degeneracy({"c": float(y.min()), "loc": 0.0, "scale": 1.0}, y) is not None


def test_one_sided_data_put_the_asymmetric_laplace_location_next_to_the_sample_minimum():
    """Its MLE is an order statistic with data on both sides: here the second smallest datum, one
    datum beyond it — the edge of the sample, flagged."""
    y = 0.01 + stats.expon.rvs(scale=0.02, size=1000, random_state=np.random.default_rng(8))
    ranking = rank_families(y, families=["laplace_asymmetric", "expon", "gamma"])
    row = next(r for r in ranking.rows if r.family == "laplace_asymmetric")
    assert row.params["loc"] == np.sort(y)[1] and "sample min (1 of 1000 data beyond it)" in row.degenerate
    assert [r.family for r in ranking.candidates] == [r.family for r in ranking.ranked
                                                      if r.family != "laplace_asymmetric"]


def test_a_theta_outside_the_sample_or_not_finite_is_degenerate():
    """A positive family whose fitted mean lies beyond the data, or does not exist (Pareto α ≤ 1)."""
    y = sample("norm", n=500) + 1.0                                    # data around 1.3, spread 0.1
    assert "beyond the sample min" in FAMILIES["halfnorm"].degeneracy({"loc": 0.0, "scale": 0.5}, y)
    assert "no finite" in FAMILIES["pareto"].degeneracy({"b": 0.9, "loc": 0.0, "scale": 1.0}, y)
