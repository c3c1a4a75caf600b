"""Validity domain with one uncertain parameter: the root-found intervals against brute force on a
fine grid, against the stored Monte Carlo d of the default study, and the sentence of the report."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.stats

from bayesval.campaign import packaged_study
from bayesval.campaign.runner import simulate_batch
from bayesval.errors import ParameterError
from bayesval.report.sensitivity import sentence
from bayesval.study.validity_domain import parameter_range, study_validity_domain, validity_intervals

DATA = Path(__file__).resolve().parent / "data" / "demo_d.npz"
FINE = 401


@pytest.fixture(scope="module")
def study():
    return packaged_study("thesis_90deg_turn.toml")


@pytest.fixture(scope="module")
def domain(study):
    return study_validity_domain(study)


@pytest.fixture(scope="module")
def brute(study):
    x = np.linspace(0.0, 1.0, FINE)
    return x, simulate_batch(study, {"payload_fraction": x}, np.arange(FINE)).results


def test_intervals_match_brute_force_on_a_fine_grid_to_the_grid_step(study, domain, brute):
    x, res = brute
    step = x[1] - x[0]
    for j, tc in enumerate(study.test_case_names):
        for k, m in enumerate(study.metric_keys):
            ok = res["d"].values[:, j, k] <= study.epsilon[m]
            iv = domain[tc][m]["intervals"]["payload_fraction"]
            inside = np.zeros(FINE, bool)
            for a, b in iv:
                inside |= (x >= a) & (x <= b)
            # every grid point farther than one step from an interval end is classified alike
            ends = np.array([e for pair in iv for e in pair if 0.0 < e < 1.0])
            far = np.ones(FINE, bool) if ends.size == 0 else (
                np.abs(x[:, None] - ends[None, :]).min(axis=1) > step)
            np.testing.assert_array_equal(inside[far], ok[far], err_msg=f"{tc} {m}")
            # and each grid transition lies within one step of a crossing
            for i in np.flatnonzero(ok[:-1] != ok[1:]):
                assert ends.size and np.abs(ends - 0.5 * (x[i] + x[i + 1])).min() <= step, (tc, m, x[i])


def test_valid_share_agrees_with_the_stored_monte_carlo_samples(study, domain):
    data = np.load(DATA)
    for tc in study.test_case_names:
        for m in study.metric_keys:
            d = data[f"{tc}/{m}"]
            share = float(np.mean(d <= study.epsilon[m]))
            # 1000 independent draws of U(0, 1): the share is binomial about the exact one
            exact = domain[tc][m]["valid_share"]
            assert abs(share - exact) <= 4 * np.sqrt(max(exact * (1 - exact), 1e-3) / d.size) + 1e-9, (tc, m)


def test_one_crossing_of_a_known_function_is_found_to_xtol():
    roots = {"a": 0.3, "b": 0.71234}

    def evaluate(x):
        return {k: np.abs(x - r) * 10 for k, r in roots.items()} | {"always": np.zeros_like(x)}

    got = validity_intervals(evaluate, 0.0, 1.0, {"a": 1.0, "b": 0.5, "always": 0.1}, grid=9, xtol=1e-9)
    (a0, a1), = got["a"]["intervals"]
    assert a0 == pytest.approx(0.2, abs=1e-9) and a1 == pytest.approx(0.4, abs=1e-9)
    (b0, b1), = got["b"]["intervals"]
    assert b0 == pytest.approx(0.66234, abs=1e-9) and b1 == pytest.approx(0.76234, abs=1e-9)
    assert got["always"]["intervals"] == [[0.0, 1.0]]


def test_range_of_unbounded_distributions_and_no_uncertain_parameter(study):
    lo, hi = parameter_range(scipy.stats.norm(2.0, 0.5))
    assert lo == pytest.approx(2.0 - 0.5 * 3.090232, rel=1e-6) and hi == pytest.approx(2.0 + 0.5 * 3.090232)
    none = study.spec.model_copy(update={"uncertain": {}})
    from bayesval.campaign.config import Study

    with pytest.raises(ParameterError):
        study_validity_domain(Study(none, study.source))


def test_the_sentence():
    whole = {"intervals": {"p": [[0.0, 1.0]]}, "range": [0.0, 1.0]}
    part = {"intervals": {"p": [[0.0, 0.63]]}, "range": [0.0, 1.0]}
    s = sentence("TC1", "p", {"a": whole, "b": part, "c": whole}, {"b": "the off-tracking"})
    assert s == ("TC1 is valid for p in [0, 0.63] on the off-tracking; for all other metrics over the "
                 "whole range.")
    assert sentence("TC2", "p", {"a": whole}) == "TC2 is valid for every metric over the whole range."
