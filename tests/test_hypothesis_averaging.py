"""Family-averaged inference: each family's evidence against direct quadrature of likelihood × prior,
weights that concentrate on the generating family, and the invariants of the mixture."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy import special, stats

from bayesval.errors import ParameterError
from bayesval.hypothesis.averaging import EVIDENCE_SLACK, WEIGHT_FLOOR, averaged_functional, model_weights
from bayesval.likelihood.ranking import rank_families

DEMO = np.load(Path(__file__).parent / "data" / "demo_d.npz")
ROW_KEYS = {"family", "log_evidence", "weight", "p_h0"}


def _log_trapezoid(logf: np.ndarray, *grids: np.ndarray) -> float:
    """ln ∫ exp(logf) over a tensor grid, by the trapezoid rule in each dimension."""
    m = np.max(logf)
    v = np.exp(logf - m)
    for axis, g in reversed(list(enumerate(grids))):
        v = np.trapezoid(v, g, axis=axis)
    return float(m + np.log(v))


def _row(result, family):
    return next(r for r in result.families if r.family == family)


def test_beta_evidence_equals_direct_quadrature():
    """Beta with σ = sd(y) fixed (Eq. 5.2): ln ∫_0^1 Π beta(y_i; μκ, (1 − μ)κ) dμ on a fine grid."""
    y = stats.beta.rvs(3.0, 80.0, size=400, random_state=np.random.default_rng(1))
    sigma, n = float(np.std(y)), y.size
    theta = np.linspace(1e-5, 0.2, 400_001)              # the likelihood is nil beyond 0.2
    kappa = theta * (1 - theta) / sigma**2 - 1
    ok = kappa > 0
    a, b = theta[ok] * kappa[ok], (1 - theta[ok]) * kappa[ok]
    ll = np.full(theta.size, -np.inf)                      # the beta density, summed over the data
    ll[ok] = (a - 1) * np.log(y).sum() + (b - 1) * np.log1p(-y).sum() - n * special.betaln(a, b)
    direct = _log_trapezoid(ll, theta)
    r = averaged_functional(y, "mean", 0.06, families=["beta"], k=1, random_seed=0)
    assert _row(r, "beta").log_evidence == pytest.approx(direct, abs=0.05)


def test_asymmetric_laplace_evidence_equals_direct_quadrature():
    """AL(μ, b, κ), Eq. 5.3: μ ~ U(0, 1), rate b ~ HalfNormal(20/sd(y)), κ ~ U(0, 50); the density
    b/(κ + 1/κ)·exp(−b·(κ·Σ(y − μ)⁺ + Σ(μ − y)⁺/κ)) integrated on a 3-D grid over the bulk, found on
    a coarse grid first."""
    y = stats.laplace_asymmetric.rvs(1.4, loc=0.03, scale=0.005, size=300,
                                     random_state=np.random.default_rng(2))
    n, s_b = y.size, 20.0 / float(np.std(y))
    kappa0, mu0, scale0 = stats.laplace_asymmetric.fit(y)

    def log_joint(mu, b, kappa):                           # (μ, b, κ) on a tensor grid
        above = np.maximum(y[None, :] - mu[:, None], 0).sum(axis=1)[:, None, None]
        below = np.maximum(mu[:, None] - y[None, :], 0).sum(axis=1)[:, None, None]
        bb, kk = b[None, :, None], kappa[None, None, :]
        ll = n * (np.log(bb) - np.log(kk + 1 / kk)) - bb * (kk * above + below / kk)
        log_prior = 0.5 * np.log(2 / np.pi) - np.log(s_b) - 0.5 * (bb / s_b) ** 2 - np.log(50.0)
        return ll + log_prior

    grids = [np.linspace(mu0 - 0.02, mu0 + 0.02, 201), np.linspace(0.2, 3.0, 141) / scale0,
             np.linspace(0.2, 4.0, 141) * kappa0]
    coarse = log_joint(*grids)
    bulk = []
    for axis, g in enumerate(grids):
        profile = coarse.max(axis=tuple(i for i in range(3) if i != axis))
        inside = g[profile > coarse.max() - 40]
        assert inside[0] > g[0] and inside[-1] < g[-1]      # the coarse grid holds the bulk
        step = g[1] - g[0]
        bulk.append((inside[0] - step, inside[-1] + step))
    mu = np.linspace(*bulk[0], 1201)
    b, kappa = np.linspace(*bulk[1], 241), np.linspace(*bulk[2], 241)
    per_mu = np.empty(mu.size)                              # ln ∫∫ over (b, κ) for each μ
    for i in range(0, mu.size, 100):
        lj = log_joint(mu[i:i + 100], b, kappa)
        m = lj.max(axis=(1, 2))
        inner = np.trapezoid(np.trapezoid(np.exp(lj - m[:, None, None]), kappa, axis=2), b, axis=1)
        per_mu[i:i + 100] = m + np.log(inner)
    direct = _log_trapezoid(per_mu, mu)
    r = averaged_functional(y, "median", 0.06, families=["laplace_asymmetric", "laplace"], k=2,
                            random_seed=0)
    assert _row(r, "laplace_asymmetric").log_evidence == pytest.approx(direct, abs=0.05)


@pytest.mark.slow
def test_weights_concentrate_on_the_generating_family():
    rng = np.random.default_rng(5)
    y = stats.laplace_asymmetric.rvs(1.5, loc=0.03, scale=0.004, size=1000, random_state=rng)
    r = averaged_functional(y, "quantile:0.95", 0.06, random_seed=1)
    assert _row(r, "laplace_asymmetric").weight > 0.99
    # normal data: the weight goes to the normal and the families that hold it as a limit
    y = stats.norm.rvs(0.05, 0.008, size=1000, random_state=rng)
    r = averaged_functional(y, "mean", 0.06, random_seed=1)
    shape = {"norm", "t", "skewnorm", "truncnorm", "exponnorm", "vonmises"}
    assert sum(row.weight for row in r.families if row.family in shape) > 0.99
    assert max(r.families, key=lambda row: row.weight).family == "norm"


def test_mixture_invariants_and_record():
    y = DEMO["TC1/rise_time_lat_acc_tractor"]
    ranking = rank_families(y)
    r = averaged_functional(y, "coverage", 0.03, ranking=ranking, k=3, random_seed=2)
    w = np.array([row.weight for row in r.families])
    assert len(r.families) == 3 and w.sum() == pytest.approx(1.0)
    computed = [row for row in r.families if np.isfinite(row.p_h0)]
    # a family whose weight cannot matter enters by its prior only; the mixture is over the others
    assert all(row.weight < WEIGHT_FLOOR for row in r.families if row not in computed)
    wc = np.array([row.weight for row in computed])
    assert r.p_h0 == pytest.approx(float(np.dot(wc, [row.p_h0 for row in computed])) / wc.sum(), rel=1e-9,
                                   abs=1e-300)
    means = [m.posterior_mean for m in r.members]
    assert r.posterior_mean == pytest.approx(float(np.dot(wc / wc.sum(), means)))
    lz = np.array([row.log_evidence for row in r.families])
    assert np.allclose(w, np.exp(lz - special.logsumexp(lz)))
    for row in r.families:          # a proper prior cannot give more evidence than the best fit
        assert row.log_evidence <= ranking.fits[row.family].loglik + EVIDENCE_SLACK
    d = r.to_dict()
    assert d["family"] == "auto" and all(set(row) == ROW_KEYS for row in d["families"])
    assert [row["family"] for row in d["families"]] == [row.family for row in ranking.ranked][:3] or \
        any(n.startswith("skipped") for n in r.notes)


@pytest.mark.slow
def test_demo_datasets_averaged():
    off, yaw = DEMO["TC1/peak_low_speed_offtracking"], DEMO["TC1/peak_yaw_rate_tractor"]
    for spec in ["mean", "coverage"]:
        bad = averaged_functional(off, spec, 0.06, random_seed=0)
        good = averaged_functional(yaw, spec, 0.06, random_seed=0)
        assert (bad.decision_pe, bad.decision_mc) == ("invalid", "invalid"), spec
        assert (good.decision_pe, good.decision_mc) == ("valid", "valid"), spec


def test_model_weights_are_stable_in_logs():
    w = model_weights(np.array([4000.0, 3990.0, -np.inf]))
    assert w == pytest.approx([1 / (1 + math.exp(-10)), math.exp(-10) / (1 + math.exp(-10)), 0.0])


def test_location_cannot_be_averaged():
    with pytest.raises(ParameterError) as info:
        averaged_functional(DEMO["TC1/peak_yaw_rate_tractor"], "location", 0.06)
    assert "cannot be averaged" in info.value.reason


def test_a_family_bounded_far_below_is_not_integrated_and_changes_nothing(monkeypatch):
    """p(y | M) ≤ max L for a proper prior: a family whose best fit lies 30 nats under the best evidence
    has weight < 1e-13; skipping its quadrature must leave P(H0 | y) as the full computation gives it."""
    import bayesval.hypothesis.averaging as averaging

    y = DEMO["TC1/peak_yaw_rate_tractor"]
    ranking = rank_families(y)
    fast = averaged_functional(y, "mean", 0.06, ranking=ranking, random_seed=3)
    bounded = [row for row in fast.families if row.weight == 0.0 and math.isnan(row.log_evidence)]
    assert bounded, "the demo's yaw rate has families far below the best (the normal, 45 nats)"
    assert any(n.startswith("evidence not computed") for n in fast.notes)
    monkeypatch.setattr(averaging, "NEGLIGIBLE_NATS", math.inf)
    full = averaged_functional(y, "mean", 0.06, ranking=ranking, random_seed=3)
    assert [row.family for row in full.families] == [row.family for row in fast.families]
    by_name = {row.family: row for row in full.families}
    for row in bounded:             # the bound held: the computed weight is negligible indeed
        assert by_name[row.family].weight < 1e-13
        assert by_name[row.family].log_evidence <= ranking.fits[row.family].loglik + EVIDENCE_SLACK
    assert fast.p_h0 == pytest.approx(full.p_h0, rel=1e-9, abs=1e-300)
    assert fast.posterior_mean == pytest.approx(full.posterior_mean, rel=1e-9)


def test_a_mixture_of_draws_is_as_good_as_its_poorest_weighted_member():
    from bayesval.hypothesis.averaging import mixture_probability
    from bayesval.hypothesis.functionals import H0Probability

    good = H0Probability.from_draws(np.ones(4000, dtype=bool))
    poor = H0Probability.from_draws(np.ones(4000, dtype=bool), n_eff=2.3)
    exact = H0Probability.exact(0.0, -5.0)
    mixed = mixture_probability([good, poor, exact], np.array([0.5, 0.5 - 1e-13, 1e-13]))
    assert (mixed.n_draws, mixed.n_eff) == (4000, 2.3)
    assert "effective sample size 2" in mixed.describe()
    # a member of no weight does not speak for the mixture
    assert mixture_probability([good, poor], np.array([1.0, 0.0])).n_eff == 4000
