"""Posterior predictive checks: the tail of Eq. 2.5, the biased flag and its exclusion note."""

from __future__ import annotations

import arviz as az
import numpy as np
import pytest
from test_hypothesis_closed_form import KnownSigmaNormal, data

from bayesval.errors import ParameterError
from bayesval.hypothesis import parameter_estimation, posterior_predictive_check
from bayesval.hypothesis.ppc import bayesian_p_value


def test_p_value_is_upper_tail_of_eq_2_5():
    sims = np.arange(100.0)
    assert bayesian_p_value(sims, 75.0) == pytest.approx(0.25)     # T_sim ≥ T_obs: 75..99
    assert bayesian_p_value(sims, -1.0) == 1.0


def test_well_specified_model_is_not_biased():
    fam = KnownSigmaNormal(0.05)
    y = np.random.default_rng(0).normal(0.04, 0.05, 800)
    pe = parameter_estimation(y, fam, 0.06, random_seed=1)
    r = posterior_predictive_check(y, fam, pe, random_seed=2)
    assert set(r.p_values) == {"mean", "sd", "median", "q95"}
    assert not r.biased and not r.excluded_from_decision
    assert 0.2 < r.p_values["mean"] < 0.8


def test_model_predicting_too_high_values_gives_p_near_one_and_is_excluded():
    fam = KnownSigmaNormal(0.05)
    y = data(0.03, 0.05, 500)
    # a posterior far above the data: the simulated means exceed the observed one
    idata = az.from_dict(posterior={"theta": np.full((2, 200), 0.08)})
    r = posterior_predictive_check(y, fam, idata, random_seed=3)
    assert r.p_values["mean"] > 0.99
    assert r.biased and r.excluded_from_decision
    assert "§5.3.2.2" in r.note
    kept = posterior_predictive_check(y, fam, idata, random_seed=3, exclude_biased=False)
    assert kept.biased and not kept.excluded_from_decision


def test_wrong_spread_is_caught_by_the_sd_statistic():
    fam = KnownSigmaNormal(0.01)                          # model σ far below the data's 0.05
    y = np.random.default_rng(4).normal(0.04, 0.05, 500)
    pe = parameter_estimation(y, fam, 0.06, random_seed=5)
    r = posterior_predictive_check(y, fam, pe, random_seed=6)
    assert r.p_values["sd"] < 0.01 and r.biased


def test_bad_band_and_missing_variables_raise():
    fam = KnownSigmaNormal(0.05)
    y = data(0.03, 0.05, 100)
    idata = az.from_dict(posterior={"theta": np.full((1, 50), 0.03)})
    with pytest.raises(ParameterError, match="band"):
        posterior_predictive_check(y, fam, idata, band=(0.9, 0.1))
    with pytest.raises(ParameterError, match="posterior"):
        posterior_predictive_check(y, fam, az.from_dict(posterior={"mu": np.zeros((1, 5))}))


def test_band_is_configurable_to_the_thesis_judgement():
    """p = 0.15 for the mean (RWA, Table 5.5): inside the default band, biased with (0.2, 0.8)."""
    fam = KnownSigmaNormal(0.05)
    y = data(0.03, 0.05, 400)
    s = 0.05 / np.sqrt(400)
    # draws placed so that Pr(mean_sim ≥ 0.03) ≈ 0.15 (the predictive sd of the mean is √2·s)
    theta = np.random.default_rng(7).normal(0.03 - 1.47 * s, s, (2, 500))
    idata = az.from_dict(posterior={"theta": theta})
    mean_only = {"mean": lambda x: np.mean(x, axis=-1)}
    default = posterior_predictive_check(y, fam, idata, random_seed=8, statistics=mean_only)
    strict = posterior_predictive_check(y, fam, idata, random_seed=8, band=(0.2, 0.8), statistics=mean_only)
    assert 0.1 < default.p_values["mean"] < 0.2
    assert not default.biased and strict.biased
