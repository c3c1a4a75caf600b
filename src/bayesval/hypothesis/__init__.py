"""Bayesian hypothesis tests on the relative differences d of one metric (thesis §4.3–4.5, §6.3).

The thesis's test on the location parameter θ_l of a likelihood family, H0: θ_l ≤ ε:

* :func:`parameter_estimation` — 95 % HDI of θ_l against the ROPE [0, ε] (§4.4);
* :func:`model_comparison` — Bayes factor B01, confidence κ, Table 2.1 category (§4.5);
  :func:`model_comparison_scan` the same over a grid of ε in one pass;
* :func:`posterior_predictive_check` — Bayesian p-values (Eq. 2.5) and the ``biased`` flag;
* :class:`DatasetEvidence` — the exact integrals of one dataset, computed once and shared by the
  three first (pass it as ``evidence=``) and by family averaging (``log_evidence``).

Hypotheses on functionals that mean the same in every family (mean, median, quantiles, coverage
P(d ≤ ε) ≥ c), by one family, family-free (Bayesian bootstrap, binomial coverage test) or
family-averaged: :func:`functional_hypothesis` (:mod:`.functionals`, :mod:`.bootstrap`,
:mod:`.averaging`). Several metrics of the same samples at once: :func:`joint_hypothesis`
(P(every H0_j | d), :mod:`.joint`); two groups that are not paired (measured runs against a model):
:func:`two_sample_hypothesis` (:mod:`.two_sample`). The decision rules are :mod:`.decisions`.
"""

from bayesval.hypothesis.inference import functional_hypothesis
from bayesval.hypothesis.joint import joint_hypothesis
from bayesval.hypothesis.model_comparison import model_comparison, model_comparison_scan
from bayesval.hypothesis.parameter_estimation import parameter_estimation
from bayesval.hypothesis.ppc import posterior_predictive_check
from bayesval.hypothesis.quadrature import DatasetEvidence, EvidenceSet
from bayesval.hypothesis.two_sample import two_sample_hypothesis

__all__ = ["DatasetEvidence", "EvidenceSet", "functional_hypothesis", "joint_hypothesis", "model_comparison",
           "model_comparison_scan", "parameter_estimation", "posterior_predictive_check",
           "two_sample_hypothesis"]
