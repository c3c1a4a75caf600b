"""Validity domain with one uncertain parameter: the intervals of it where d ≤ ε, per test case and
metric, found by root finding on the models (d is a deterministic, smooth function of the parameter),
not from a histogram of samples.

Method (:func:`validity_intervals`): d − ε on an even grid of ``grid`` points over the parameter's
range (the support of its distribution, or its 0.001 and 0.999 quantiles where the support is
unbounded); every grid cell whose ends lie on different sides of ε holds a crossing, which vectorised
bisection locates to ``xtol`` — every bisection step is one batch of the models for all crossings of
all test cases and metrics at once. A point where d is not finite counts as not valid. Two crossings
inside one grid cell (d dipping under ε and back within 1/(grid − 1) of the range) are not seen.

``valid_share``: the probability mass of the intervals under the parameter's distribution.
With two or more uncertain parameters :func:`study_validity_domain` hands over to the Gaussian-process
metamodel of :mod:`bayesval.study.validity_metamodel`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from bayesval.errors import ParameterError

#: a record's entries that only feed the report's figures (not written to results.json)
FIGURE_ONLY = ("curve", "map")
#: the method string recorded in results.json
METHOD = "root finding: grid of {grid} points, bisection of each crossing to {xtol:.3g}"
#: quantiles that bound the range of a parameter whose distribution has unbounded support
TAIL = 1e-3

EvaluateD = Callable[[np.ndarray], Mapping[Any, np.ndarray]]


def parameter_range(dist: Any) -> tuple[float, float]:
    """The range the domain is sought in: the distribution's support, or its 0.001/0.999 quantiles."""
    lo, hi = (float(v) for v in dist.support())
    if not np.isfinite(lo):
        lo = float(dist.ppf(TAIL))
    if not np.isfinite(hi):
        hi = float(dist.ppf(1 - TAIL))
    return lo, hi


def validity_intervals(evaluate: EvaluateD, lo: float, hi: float, eps: Mapping[Any, float], *,
                       grid: int = 33, xtol: float | None = None) -> dict[Any, dict[str, Any]]:
    """``{key: {"intervals": [[a, b], ...], "crossings": [...], "grid": (x, d), "runs"}}`` for every key of
    ``eps``; ``evaluate(x)`` returns d at the parameter values ``x`` for every key (one batch).
    ``xtol`` (default 1e-6 of the range) is the width each crossing is bisected to; ``runs`` counts the
    parameter values evaluated (grid and bisection, shared by all keys)."""
    if not hi > lo:
        raise ParameterError("range", (lo, hi), "need lo < hi")
    xtol = 1e-6 * (hi - lo) if xtol is None else float(xtol)
    x = np.linspace(lo, hi, int(grid))
    d_grid = {k: np.asarray(v, float) for k, v in evaluate(x).items() if k in eps}
    runs = x.size
    ok = {k: np.nan_to_num(d, nan=np.inf) <= eps[k] for k, d in d_grid.items()}
    # brackets: (key, a, b) with ok(a) != ok(b); a is kept on the side of the left grid point
    keys, a, b, left_ok = [], [], [], []
    for k, v in ok.items():
        for i in np.flatnonzero(v[:-1] != v[1:]):
            keys.append(k)
            a.append(x[i])
            b.append(x[i + 1])
            left_ok.append(v[i])
    a, b, left_ok = np.array(a, float), np.array(b, float), np.array(left_ok, bool)
    while a.size and np.max(b - a) > xtol:
        m = 0.5 * (a + b)
        d_mid = evaluate(m)
        runs += m.size
        mid_ok = np.array([np.nan_to_num(d_mid[k][j], nan=np.inf) <= eps[k] for j, k in enumerate(keys)])
        same = mid_ok == left_ok
        a = np.where(same, m, a)
        b = np.where(same, b, m)
    roots: dict[Any, list[float]] = {k: [] for k in ok}
    for k, r in zip(keys, 0.5 * (a + b), strict=True):
        roots[k].append(float(r))
    out = {}
    for k, v in ok.items():
        edges = [lo, *roots[k], hi]
        state = bool(v[0])
        intervals = []
        for s, e in zip(edges[:-1], edges[1:], strict=True):
            if state:
                intervals.append([float(s), float(e)])
            state = not state
        out[k] = {"intervals": intervals, "crossings": roots[k], "grid": (x, d_grid[k]), "runs": runs}
    return out


def study_validity_domain(study, grid: int = 33, xtol: float | None = None,
                          **metamodel: Any) -> dict[str, dict[str, dict]]:
    """``{TC: {metric: {"intervals": {parameter: [[lo, hi], ...]}, "valid_share", "method", "range",
    "epsilon", "curve"}}}`` of a study with exactly one uncertain parameter (``curve``: x and d on
    the grid, for the figure; not written to results.json). With several, the records of
    :func:`bayesval.study.validity_metamodel.study_metamodel_domain` (``metamodel``: its options)."""
    from bayesval.campaign.plugins import reference_for
    from bayesval.campaign.runner import simulate_batch
    from bayesval.vehicles.protocol import GivenRuns

    names = list(study.spec.uncertain)
    if isinstance(reference_for(study), GivenRuns):
        raise ParameterError("reference.model", study.spec.reference.model,
                             "recorded runs cannot be run at new parameter values", study.source)
    if not names:
        raise ParameterError("uncertain", names, "the validity domain needs an uncertain parameter",
                             study.source)
    if len(names) > 1:   # several: the Gaussian-process metamodel
        from bayesval.study.validity_metamodel import study_metamodel_domain

        return study_metamodel_domain(study, **metamodel)
    name = names[0]
    dist = study.spec.uncertain[name].frozen()
    lo, hi = parameter_range(dist)
    tcs, metrics, eps = study.test_case_names, study.metric_keys, study.epsilon

    def evaluate(x: np.ndarray) -> dict:
        d = simulate_batch(study, {name: np.asarray(x, float)}, np.arange(x.size)).results["d"].values
        return {(tc, m): d[:, j, k] for j, tc in enumerate(tcs) for k, m in enumerate(metrics)}

    found = validity_intervals(evaluate, lo, hi, {(tc, m): eps[m] for tc in tcs for m in metrics},
                               grid=grid, xtol=xtol)
    method = METHOD.format(grid=grid, xtol=1e-6 * (hi - lo) if xtol is None else xtol)
    out: dict[str, dict[str, dict]] = {tc: {} for tc in tcs}
    for (tc, m), f in found.items():
        share = sum(float(dist.cdf(b) - dist.cdf(a)) for a, b in f["intervals"])
        out[tc][m] = {"intervals": {name: f["intervals"]}, "valid_share": share, "method": method,
                      "range": [lo, hi], "epsilon": eps[m], "runs": f["runs"], "curve": f["grid"]}
    return out
