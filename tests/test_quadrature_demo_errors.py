"""The exact inference on every dataset of the default demo under the top five families of its ranking:
no numerical failure where there is none, and error estimates that bound the actual error.

Datasets: the 24 datasets of d of the default study (``tests/data/demo_d.npz``), each at the ε of its
metric (Table 5.4, from the packaged study file); families: the first five of
:func:`bayesval.likelihood.ranking.rank_families` on it (18 families in all).

* Every case: the log evidence and log10 B01 have finite error estimates far below what could move
  a decision, and model comparison reports no numerical failure. (Before the rounding error was
  weighted by each node's share, a far-tail node gave weibull_min on TC3 off-tracking an estimate of
  10¹⁰⁷ nats and gumbel_r on TC3 trailer lateral acceleration 55 nats: failures of clear decisions.)
* Against the independent dense quadrature of ``reference_quadrature.py`` where it supports the
  family — the asymmetric Laplace (17 of the 120 cases): |log10 B01 − reference| ≤ the stated error.
  The reference does not support the other 17 families here (truncnorm, norm, vonmises, t, cauchy,
  laplace, weibull_min, halfnorm, uniform, rice, gumbel_r, invgamma, lognorm, beta, pareto, gamma;
  and skewnorm, whose reference needs hand-placed mass windows and seconds per θ node).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import reference_quadrature as ref

from bayesval.campaign.config import load_study
from bayesval.hypothesis import DatasetEvidence, model_comparison
from bayesval.hypothesis.averaging import MAX_EVIDENCE_ERROR
from bayesval.likelihood.families import get_family
from bayesval.likelihood.ranking import rank_families

DEMO = np.load(Path(__file__).parent / "data" / "demo_d.npz")
KEYS = [k for k in DEMO.files if "/" in k]
TOP = 5
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def cases():
    """(dataset, family, ε, evidence, model comparison) for every dataset and its top-5 families."""
    eps_of = load_study().epsilon
    out = []
    for key in KEYS:
        y = DEMO[key]
        eps = float(eps_of[key.split("/", 1)[1]])
        for row in rank_families(y).ranked[:TOP]:
            fam = get_family(row.family)
            ev = DatasetEvidence(y, fam)
            out.append((key, row.family, eps, ev, model_comparison(y, fam, eps, evidence=ev)))
    return out


def test_the_demo_has_its_datasets_and_families(cases):
    assert len(KEYS) == 24 and len(cases) == 24 * TOP
    assert len({family for _, family, *_ in cases}) == 18


def test_no_numerical_failure_of_a_clear_case(cases):
    """Every case of the demo is clear: log10 B01 lies far from the threshold log10 9 = 0.95 of κ = 0.9
    (the nearest, the skew normal on TC1 off-tracking, at 0.19 ± 2e-4), so none may fail."""
    failed = []
    for key, family, _eps, ev, mc in cases:
        ok = (mc.numerical == "ok" and ev.log_evidence_error < MAX_EVIDENCE_ERROR
              and math.isfinite(mc.log10_bf01_error) and mc.log10_bf01_error < 0.5)
        if not ok:
            failed.append((key, family, mc.log10_bf01, mc.log10_bf01_error, ev.log_evidence_error,
                           mc.numerical_reason))
    assert not failed, failed


def test_error_estimates_bound_the_reference(cases):
    checked = 0
    for key, family, eps, ev, mc in cases:
        if family != "laplace_asymmetric":
            continue
        y = ev.y
        scale = ev.family.nuisance_priors(y)["b"].scale
        # κ window located on 61 points, θ window on 201 (the defaults 241 and 801 give the same value
        # to 1e-12 on TC2 peak yaw rate; they cost five times as much)
        expected = ref.log10_bf01(lambda mu, y=y, s=scale: ref.al_log_m(y, mu, s, n_scan=61), y, eps,
                                  n_coarse=201)
        assert abs(mc.log10_bf01 - expected) <= mc.log10_bf01_error, (key, mc.log10_bf01,
                                                                       mc.log10_bf01_error, expected)
        checked += 1
    assert checked == 17
