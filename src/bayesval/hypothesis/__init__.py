"""Bayesian interval hypothesis tests on the location parameter of the likelihood (thesis §4.3–4.5).

* :func:`parameter_estimation` — 95 % HDI of θ_l against the ROPE [0, ε] (§4.4);
* :func:`model_comparison` — Bayes factor B01, confidence κ, Table 2.1 category (§4.5);
  :func:`model_comparison_scan` the same over a grid of ε in one pass;
* :func:`posterior_predictive_check` — Bayesian p-values (Eq. 2.5) and the ``biased`` flag;
* :class:`DatasetEvidence` — the exact integrals of one dataset, computed once and shared by the
  three first (pass it as ``evidence=``) and by family averaging (``log_evidence``).
"""

from bayesval.hypothesis.model_comparison import model_comparison, model_comparison_scan
from bayesval.hypothesis.parameter_estimation import parameter_estimation
from bayesval.hypothesis.ppc import posterior_predictive_check
from bayesval.hypothesis.quadrature import DatasetEvidence

__all__ = ["DatasetEvidence", "model_comparison", "model_comparison_scan", "parameter_estimation",
           "posterior_predictive_check"]
