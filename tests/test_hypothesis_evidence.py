"""Confidence κ (Eqs. 2.9/2.10), Table 2.1 categories with their mirror for H1, and decisions."""

from __future__ import annotations

import math
import warnings

import pytest

from bayesval.errors import ParameterError
from bayesval.hypothesis.evidence import bf01_float, category, confidence, decide, log10_posterior_odds


@pytest.mark.parametrize("bf", [0.01, 0.3, 1.0, 3.0, 10.0, 57.0, 1e6])
def test_confidence_equals_eq_2_10_for_equal_priors(bf):
    assert confidence(math.log10(bf)) == pytest.approx(bf / (1 + bf), rel=1e-12)


@pytest.mark.parametrize("bf, p0", [(3.0, 0.2), (0.5, 0.9), (20.0, 0.5)])
def test_confidence_equals_eq_2_9_with_prior_odds(bf, p0):
    expected = bf * p0 / ((1 - p0) + bf * p0)
    assert confidence(math.log10(bf), p0) == pytest.approx(expected, rel=1e-12)
    assert log10_posterior_odds(math.log10(bf), p0) == pytest.approx(math.log10(expected / (1 - expected)))


def test_confidence_is_stable_at_extreme_evidence():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert confidence(5000.0) == 1.0
        assert confidence(-5000.0) == 0.0
    assert bf01_float(5000.0) is None and bf01_float(-5000.0) is None
    assert bf01_float(2.0) == pytest.approx(100.0)


@pytest.mark.parametrize("bf, expected", [
    (1.5, "anecdotal evidence for H0"), (3.0, "moderate evidence for H0"),
    (9.99, "moderate evidence for H0"), (10.0, "strong evidence for H0"),
    (30.0, "very strong evidence for H0"), (150.0, "extreme evidence for H0"),
    (1 / 1.5, "anecdotal evidence for H1"), (1 / 5, "moderate evidence for H1"),
    (1 / 20, "strong evidence for H1"), (1 / 50, "very strong evidence for H1"),
    (1e-300, "extreme evidence for H1"),
])
def test_table_2_1_categories_and_mirror(bf, expected):
    assert category(math.log10(bf)) == expected


def test_table_2_1_confidence_bounds():
    """The κ column of Table 2.1: 75 %, 90.91 %, 96.78 %, 99 % at B01 = 3, 10, 30, 100."""
    for bf, kappa in [(3, 0.75), (10, 0.9091), (30, 0.9678), (100, 0.9901)]:
        assert confidence(math.log10(bf)) == pytest.approx(kappa, abs=5e-4)


def test_decision_valid_iff_kappa_reaches_threshold():
    assert decide(0.90) == "valid"
    assert decide(0.8999) == "inconclusive"
    assert decide(0.05) == "invalid"
    assert decide(0.97, threshold=0.99) == "inconclusive"
    with pytest.raises(ParameterError, match="threshold"):
        decide(0.5, threshold=1.5)
    with pytest.raises(ParameterError, match="log10_bf01"):
        category(float("nan"))
    # a hypothesis the data make impossible (bounded support) gives an exact, infinite B01
    assert category(float("inf")) == "extreme evidence for H0"
    assert category(float("-inf")) == "extreme evidence for H1"
    assert confidence(float("-inf")) == 0.0 and confidence(float("inf")) == 1.0
    assert bf01_float(float("-inf")) == 0.0 and bf01_float(float("inf")) is None
