"""Exact integration of the statistical model of §4.4 for one dataset.

* :mod:`.transforms` — the nuisance parameters in unbounded coordinates; the statistical model;
* :mod:`.rules` — Gauss–Kronrod and Gauss–Hermite rules in log space;
* :mod:`.nuisance` — log m(θ): nuisance integrated out (adaptive Gauss–Hermite, adaptive cubature);
* :mod:`.panels` — ∫_a^b m(θ) dθ on panels shared by every integral of the dataset;
* :mod:`.posterior` — the tabulated marginal posterior of θ and its HDI;
* :mod:`.draws` — joint draws (θ, η) by sampling-importance-resampling;
* :mod:`.evidence` — :class:`DatasetEvidence`, the per-dataset object that parameter estimation,
  model comparison, the ε scan and family averaging share; :class:`EvidenceSet` one dataset's
  evidence under several families.
"""

from bayesval.hypothesis.quadrature.evidence import (
           MAX_QUADRATURE_NUISANCE,
           DatasetEvidence,
           EvidenceSet,
           Split,
)
from bayesval.hypothesis.quadrature.panels import LogIntegral
from bayesval.hypothesis.quadrature.posterior import TabulatedPosterior

__all__ = ["MAX_QUADRATURE_NUISANCE", "DatasetEvidence", "EvidenceSet", "LogIntegral", "Split",
           "TabulatedPosterior"]
