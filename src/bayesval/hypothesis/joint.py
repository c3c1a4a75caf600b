"""Joint hypotheses over several metrics of the same samples: P(every H0_j | y), family-free.

A test case is accepted only if every included metric is valid (§5.4.2.3), but each metric is tested
alone. All metrics come from the same Monte Carlo samples, so their errors are correlated; the
Bayesian bootstrap (Rubin 1981) gives their joint posterior with one Dirichlet(1, …, 1) weight
vector w over the n samples for all m metrics at once. For each draw of w and each metric j:

* mean: E_w[d_j] = Σ_i w_i d_ij, and H0_j: E_w[d_j] ≤ ε_j;
* q-quantile (median: q = 0.5): H0_j: Q_q,w(d_j) ≤ ε_j, which for the inverted-cdf quantile of the
  weighted samples (Hyndman & Fan 1996, definition 1) is F_w,j(ε_j) = Σ_{i: d_ij ≤ ε_j} w_i ≥ q;
* coverage c: H0_j: F_w,j(ε_j) ≥ c.

P(all H0_j | y) is the share of draws in which every H0_j holds, κ = P(all | y), and the decision the
κ rule of §4.5 (:func:`bayesval.hypothesis.decisions.decide`). The marginals come from the same draws,
so P(all) ≤ min_j P(H0_j) holds draw by draw. (The bootstrap's coverage marginal is Beta(k, n − k),
the improper-prior limit of the binomial test's Beta(k + 1, n − k + 1): the two differ by one sample.)
B01 is not defined (no proper prior: module :mod:`bayesval.hypothesis.bootstrap`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from bayesval.errors import ParameterError
from bayesval.hypothesis._inputs import as_eps, check_count, check_probability
from bayesval.hypothesis.bootstrap import CHUNK, NO_PRIOR
from bayesval.hypothesis.decisions import DEFAULT_THRESHOLD, Decision, decide
from bayesval.hypothesis.functionals import Functional, H0Probability, parse_functional
from bayesval.serialize import jsonable

__all__ = ["JOINT_DRAWS", "JointResult", "joint_hypothesis"]

#: Dirichlet draws of the joint posterior (the Monte Carlo error of P(all) is ≤ 0.5/√draws = 0.0056)
JOINT_DRAWS = 8000


@dataclass
class JointResult:
    """P(every H0_j | y) over the columns ``names``, its κ and decision, and each column's marginal
    P(H0_j | y) from the same draws; ``product`` is what independence of the columns would give."""

    names: list[str]
    functionals: list[str]
    eps: list[float]
    n: int
    posterior: H0Probability
    marginals: dict[str, H0Probability]
    threshold: float
    share_all_within: float          # share of samples with d_j ≤ ε_j for every j
    draws: int
    method: str = "bayesian-bootstrap"
    notes: list[str] = field(default_factory=list)

    @property
    def p_h0(self) -> float:
        return self.posterior.p0

    @property
    def kappa(self) -> float:
        return self.p_h0

    @property
    def decision(self) -> Decision:
        return decide(self.kappa, self.threshold)

    @property
    def product(self) -> float:
        return float(math.prod(p.p0 for p in self.marginals.values()))

    @property
    def smallest_marginal(self) -> float:
        return float(min(p.p0 for p in self.marginals.values()))

    def to_dict(self) -> dict:
        return jsonable({
            "columns": self.names, "functionals": self.functionals, "eps": self.eps, "n": self.n,
            "p_h0": self.p_h0, "p_h0_bound": self.posterior.bound, "kappa": self.kappa,
            "decision": self.decision, "threshold": self.threshold,
            "marginal_p_h0": {k: p.p0 for k, p in self.marginals.items()},
            # "lower"/"upper" where every draw fell on one side: a bound (1/(draws + 1) from 0 or 1)
            "marginal_p_h0_bound": {k: p.bound for k, p in self.marginals.items()},
            "product_of_marginals": self.product, "smallest_marginal": self.smallest_marginal,
            "share_all_within_eps": self.share_all_within, "draws": self.draws, "method": self.method,
            "log10_bf01": None, "log10_bf01_reason": NO_PRIOR, "notes": self.notes,
        })


def _statistics(fs: list[Functional], y: np.ndarray, eps: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """The n × m matrix whose weighted column sums are the functionals' statistics — d itself for the
    mean, the indicator d ≤ ε for a quantile or a coverage (module docstring) — and the level each
    weighted sum is held against (ε, or q or c), with the sign that makes H0 "sum ≤ level"."""
    cols, levels = [], []
    for f, col, e in zip(fs, y.T, eps, strict=True):
        if f.kind == "mean":
            cols.append(col)
            levels.append(e)
        else:                                       # F_w(ε) ≥ level  ⇔  −F_w(ε) ≤ −level
            cols.append(-(col <= e).astype(float))
            levels.append(-(float(f.c) if f.kind == "coverage" else float(f.q)))
    return np.column_stack(cols), np.asarray(levels)


def joint_hypothesis(y, functionals: str | Functional | Sequence[str | Functional], eps, *,
                     names: Sequence[str] | None = None, draws: int = JOINT_DRAWS,
                     threshold: float = DEFAULT_THRESHOLD, random_seed: int | None = None,
                     source: str = "argument") -> JointResult:
    """P(H0_1 ∧ … ∧ H0_m | y) for the columns of ``y`` (n samples × m metrics, the same samples in
    every column) by the Bayesian bootstrap with one weight vector for all columns (module
    docstring). ``functionals`` and ``eps`` are one per column (or one for all)."""
    y = np.asarray(y, dtype=float)
    if y.ndim != 2 or y.shape[1] < 1:
        raise ParameterError("columns", y.shape, "need an n × m array: n samples of m metrics", source)
    n, m = y.shape
    names = [f"column {j}" for j in range(m)] if names is None else [str(s) for s in names]
    if len(names) != m:
        raise ParameterError("columns", names, f"{m} columns of data but {len(names)} names", source)
    if n < 10:
        raise ParameterError("data", n, "a joint test needs at least 10 samples", source)
    if not np.all(np.isfinite(y)):
        bad = sorted({names[j] for j in np.nonzero(~np.isfinite(y))[1]})
        raise ParameterError("data", "non-finite", f"NaN or infinite d in {', '.join(bad)}", source)
    fs = [functionals] * m if isinstance(functionals, str | Functional) else list(functionals)
    eps_list = [eps] * m if np.ndim(eps) == 0 else list(np.asarray(eps, dtype=float).ravel())
    if len(fs) != m or len(eps_list) != m:
        raise ParameterError("eps" if len(eps_list) != m else "functional",
                             eps_list if len(eps_list) != m else [str(f) for f in fs],
                             f"give one per column ({m}) or one for all", source)
    fs = [parse_functional(f, source) for f in fs]
    eps_list = [as_eps(e, source) for e in eps_list]
    for f in fs:
        if f.kind == "location":
            raise ParameterError("functional", "location", "θ_l is a parameter of one family; a joint test "
                                 "is family-free: mean, median, quantile:Q or coverage", source)
    threshold = check_probability("threshold", threshold, source)
    draws = check_count("draws", draws, 100, source)
    rng = np.random.default_rng(random_seed)
    stats_, levels = _statistics(fs, y, eps_list)
    in_each = np.zeros(m)
    in_all = 0
    for start in range(0, int(draws), CHUNK):
        g = rng.standard_exponential((min(CHUNK, int(draws) - start), n))       # Dirichlet(1, …, 1) × Σg
        held = g @ stats_ <= g.sum(axis=1, keepdims=True) * levels             # Σ w_i s_ij ≤ level_j
        in_each += held.sum(axis=0)
        in_all += int(held.all(axis=1).sum())

    def prob(k: float) -> H0Probability:
        return H0Probability.from_draws(np.arange(int(draws)) < int(k))

    within = np.all(y <= np.asarray(eps_list), axis=1)
    notes = [f"{int(within.sum())} of {n} samples within ε on every column"]
    return JointResult(names, [str(f) for f in fs], eps_list, n, prob(in_all),
                       {name: prob(k) for name, k in zip(names, in_each, strict=True)}, threshold,
                       float(within.mean()), int(draws), notes=notes)
