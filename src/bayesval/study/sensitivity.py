"""Global sensitivity of d, x_A and x_I to a study's uncertain parameters, through SALib.

Sobol' indices (Saltelli's sampling scheme, first-order S1 and total ST, Saltelli et al. 2010,
*Comput. Phys. Commun.* 181, 259; estimators of Jansen 1999 for ST and Saltelli 2010 for S1, as SALib
implements them) with bootstrap confidence intervals (``S1_conf``, ``ST_conf``: half-widths at
``conf_level``), or Morris elementary effects (mu*, its bootstrap half-width, sigma; Campolongo et al.
2007). Points are drawn in the unit hypercube and mapped through each parameter's own ``scipy.stats``
distribution (its ppf), so the indices are those of the study's parameter distribution, whatever it is.

One code path for every model: :func:`sobol_indices` and :func:`morris_indices` take the
distributions and a vectorised ``evaluate(samples) -> {output: values}``; :func:`study_evaluator`
makes that of a study, which runs the campaign's own
:func:`~bayesval.campaign.runner.simulate_batch` (reference once, every test case) on batches of
``chunk_size`` samples.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from bayesval.errors import ParameterError

#: quantities whose indices are computed, per test case and metric (x_I: per metric only)
QUANTITIES = ("d", "x_A", "x_I")
#: unit-cube coordinates are kept this far inside (0, 1), so unbounded distributions map to finite values
EDGE = 1e-9

Evaluate = Callable[[dict[str, np.ndarray]], Mapping[Any, np.ndarray]]


def _problem(names: list[str]) -> dict:
    return {"num_vars": len(names), "names": list(names), "bounds": [[0.0, 1.0]] * len(names)}


def to_parameters(unit: np.ndarray, distributions: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """Unit-hypercube points (n, k) as parameter values: column j through the ppf of the j-th
    (frozen ``scipy.stats``) distribution."""
    u = np.clip(np.asarray(unit, float), EDGE, 1.0 - EDGE)
    return {name: np.asarray(dist.ppf(u[:, j]), float)
            for j, (name, dist) in enumerate(distributions.items())}


def _finite(outputs: Mapping[Any, np.ndarray], n: int) -> dict[Any, np.ndarray]:
    out = {}
    for key, y in outputs.items():
        y = np.asarray(y, float).reshape(-1)
        if y.size != n:
            raise ParameterError(f"output {key}", y.size, f"evaluate returned {y.size} values for {n} points")
        out[key] = y
    return out


def sobol_indices(distributions: Mapping[str, Any], evaluate: Evaluate, n_base: int, *, seed: int = 0,
                  conf_level: float = 0.95, num_resamples: int = 200) -> dict[Any, dict[str, dict]]:
    """Sobol' S1 and ST with bootstrap half-widths, ``{output: {parameter: {"S1", "S1_conf", "ST",
    "ST_conf"}}}``, from ``n_base · (k + 2)`` evaluations (Saltelli's scheme without second-order
    terms; ``n_base`` a power of 2 for the Sobol' sequence). An output with non-finite values
    (a failed run) gets NaN indices and its count under ``"nonfinite"``."""
    from SALib.analyze import sobol as analyze
    from SALib.sample import sobol as sample

    names = list(distributions)
    _check_n(n_base, "samples", power_of_two=True)
    problem = _problem(names)
    unit = sample.sample(problem, n_base, calc_second_order=False, scramble=True, seed=seed)
    outputs = _finite(evaluate(to_parameters(unit, distributions)), unit.shape[0])
    result = {}
    for key, y in outputs.items():
        bad = int((~np.isfinite(y)).sum())
        if bad or np.ptp(y) == 0.0:   # a constant output has no variance to share out
            value = math.nan if bad else 0.0
            result[key] = {n: {"S1": value, "S1_conf": math.nan, "ST": value, "ST_conf": math.nan}
                           for n in names}
        else:
            si = analyze.analyze(problem, y, calc_second_order=False, num_resamples=num_resamples,
                                 conf_level=conf_level, seed=seed)
            result[key] = {n: {k: float(si[k][j]) for k in ("S1", "S1_conf", "ST", "ST_conf")}
                           for j, n in enumerate(names)}
        if bad:
            result[key]["nonfinite"] = bad
    return result


def morris_indices(distributions: Mapping[str, Any], evaluate: Evaluate, n_trajectories: int, *,
                   seed: int = 0, num_levels: int = 4, conf_level: float = 0.95,
                   num_resamples: int = 200) -> dict[Any, dict[str, dict]]:
    """Morris elementary effects, ``{output: {parameter: {"mu_star", "mu_star_conf", "sigma"}}}``
    (in the output's units per unit of the parameter's quantile), from ``n_trajectories · (k + 1)``
    evaluations on a ``num_levels`` grid of quantiles."""
    from SALib.analyze import morris as analyze
    from SALib.sample import morris as sample

    names = list(distributions)
    _check_n(n_trajectories, "samples", power_of_two=False)
    problem = _problem(names)
    unit = sample.sample(problem, n_trajectories, num_levels=num_levels, seed=seed)
    outputs = _finite(evaluate(to_parameters(unit, distributions)), unit.shape[0])
    result = {}
    for key, y in outputs.items():
        bad = int((~np.isfinite(y)).sum())
        if bad:
            result[key] = {n: {"mu_star": math.nan, "mu_star_conf": math.nan, "sigma": math.nan}
                           for n in names} | {"nonfinite": bad}
            continue
        si = analyze.analyze(problem, unit, y, num_resamples=num_resamples, conf_level=conf_level,
                             num_levels=num_levels, seed=seed)
        result[key] = {n: {"mu_star": float(si["mu_star"][j]), "mu_star_conf": float(si["mu_star_conf"][j]),
                           "sigma": float(si["sigma"][j])} for j, n in enumerate(names)}
    return result


def _check_n(n: int, field: str, power_of_two: bool) -> None:
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 2:
        raise ParameterError(field, n, "must be an integer >= 2", "--samples")
    if power_of_two and n & (n - 1):
        raise ParameterError(field, n, "Sobol' sampling needs a power of 2 base samples (e.g. 256, "
                             "512, 1024)", "--samples")


# ------------------------------------------------------------------------------------------ a study
def study_distributions(study) -> dict[str, Any]:
    """The study's uncertain parameters as frozen ``scipy.stats`` distributions, in file order."""
    return {name: spec.frozen() for name, spec in study.spec.uncertain.items()}


def study_evaluator(study) -> Evaluate:
    """``evaluate(samples)`` of a study: the campaign's :func:`simulate_batch` on batches of the study's
    ``chunk_size``, returning ``{(quantity, TC, metric): values}`` for d and x_A, and
    ``{("x_I", None, metric): values}`` (d of samples outside the reference's validity envelope is
    kept: sensitivity is about the function, not the decision)."""
    from bayesval.campaign.plugins import reference_for
    from bayesval.campaign.runner import simulate_batch
    from bayesval.vehicles.protocol import GivenRuns

    if isinstance(reference_for(study), GivenRuns):
        raise ParameterError("reference.model", study.spec.reference.model,
                             "recorded runs cannot be run at new parameter values: sensitivity analysis "
                             "needs a reference model that simulates", study.source)
    tcs, metrics = study.test_case_names, study.metric_keys

    def evaluate(samples: dict[str, np.ndarray]) -> dict:
        n = next(iter(samples.values())).size
        size = study.spec.chunk_size
        parts = []
        for a in range(0, n, size):
            labels = np.arange(a, min(a + size, n))
            batch = {k: v[labels] for k, v in samples.items()}
            parts.append(simulate_batch(study, batch, labels).results)
        d = np.concatenate([p["d"].values for p in parts])            # (n, tc, metric)
        x_a = np.concatenate([p["x_A"].values for p in parts])
        x_i = np.concatenate([p["x_I"].values for p in parts])          # (n, metric)
        out = {}
        for j, tc in enumerate(tcs):
            for k, m in enumerate(metrics):
                out[("d", tc, m)] = d[:, j, k]
                out[("x_A", tc, m)] = x_a[:, j, k]
        for k, m in enumerate(metrics):
            out[("x_I", None, m)] = x_i[:, k]
        return out

    return evaluate


def study_sensitivity(study, method: str = "sobol", samples: int = 512, seed: int | None = None,
                      conf_level: float = 0.95) -> dict:
    """The sensitivity of a study's d, x_A and x_I, as written to ``sensitivity.json``:
    ``{"method", "samples", "runs", "parameters", "indices": {TC: {metric: {parameter: {...}}}},
    "x_A": {TC: {metric: ...}}, "x_I": {metric: ...}}`` (``indices`` is that of d)."""
    if method not in ("sobol", "morris"):
        raise ParameterError("method", method, "expected 'sobol' or 'morris'", "--method")
    dists = study_distributions(study)
    seed = study.spec.seed if seed is None else seed
    evaluate = study_evaluator(study)
    counted: dict[str, int] = {"runs": 0}

    def counting(s):
        counted["runs"] += next(iter(s.values())).size
        return evaluate(s)

    if method == "sobol":
        raw = sobol_indices(dists, counting, samples, seed=seed, conf_level=conf_level)
    else:
        raw = morris_indices(dists, counting, samples, seed=seed, conf_level=conf_level)
    out: dict[str, Any] = {"method": method, "samples": int(samples), "runs": counted["runs"],
                           "conf_level": conf_level, "seed": int(seed),
                           "parameters": {k: str(v) for k, v in study.spec.uncertain.items()},
                           "indices": {}, "x_A": {}, "x_I": {}}
    for (quantity, tc, metric), value in raw.items():
        if quantity == "x_I":
            out["x_I"][metric] = value
        else:
            out["indices" if quantity == "d" else "x_A"].setdefault(tc, {})[metric] = value
    return out
