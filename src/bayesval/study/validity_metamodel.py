"""Validity domain with several uncertain parameters: a Gaussian-process metamodel of d per test case
and metric, its predictive probability P(d(x) ≤ ε) and the share of the parameter distribution where
the model is valid.

Method (:func:`gp_validity_domain`), in the unit hypercube u ∈ [0, 1]^k of the parameters' quantiles
(x_j = F_j⁻¹(u_j), so a uniform u is a draw of the study's parameter distribution,
:func:`bayesval.study.sensitivity.to_parameters`):

1. model runs on a scrambled Sobol' design (``n_initial`` points) and, apart, on a Latin hypercube of
   ``n_holdout`` points that are never fitted (the held-out check);
2. per key, ``GaussianProcessRegressor`` (scikit-learn; constant × anisotropic Matérn 5/2 + a small white
   term, normalised d, kernel hyper-parameters by maximum marginal likelihood) of d on u
   (Rasmussen & Williams 2006, §2.2, Eq. 2.23–2.24 for the predictive mean μ(u) and sd σ(u));
3. P(d(u) ≤ ε) = Φ((ε − μ(u)) / σ(u)) on ``n_mc`` scrambled Sobol' draws of the distribution;
   ``valid_share`` = share of draws with μ ≤ ε, ``p_valid_share`` = share with P ≥ ``level`` (0.9);
   ``share_bounds`` = [share with P ≥ level, share with P > 1 − level]: the metamodel's uncertainty
   about the share (plus ``mc_se``, the binomial standard error of a share of ``n_mc`` iid draws, a
   bound for the Sobol' draws);
4. ``rounds`` adaptive rounds (active learning near the boundary): ``n_add`` new runs at the draws where
   P(1 − P) is largest — taken in turn over the keys still undecided, kept apart from each other —
   then every key is refitted (the kernel's hyper-parameters kept between rounds, optimised again
   after the last);
5. held-out check: RMSE and largest |μ − d| on the held-out runs, and whether that largest error is
   below ε (``error_below_epsilon``).

Runs are shared by all keys (one run gives d of every test case and metric). A run whose d is not
finite is left out of that key's fit and counted (``nonfinite``). Influence: the parameters ranked by
the GP's length scales in quantile units (shorter: d changes faster along it); the two most influential
span the figure's map (the others at their medians).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import scipy.stats

from bayesval.errors import ParameterError
from bayesval.study.sensitivity import to_parameters

#: the method string recorded in results.json
METHOD = ("Gaussian-process metamodel of d (scikit-learn, Matérn 5/2, length scales in quantile units) "
          "on {fit} model runs (Sobol' design of {n0}, then {rounds} adaptive rounds of up to {add} runs "
          "where P(d <= eps) is nearest 0.5); shares over {mc} Sobol' draws of the parameter distribution; "
          "held-out check on {holdout} further runs")
#: points per axis of the figure's map
MAP_GRID = 41

EvaluateD = Callable[[dict[str, np.ndarray]], Mapping[Any, np.ndarray]]


def _kernel(k: int):
    from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

    return (ConstantKernel(1.0, (1e-3, 1e3))
            * Matern(length_scale=np.full(k, 0.5), length_scale_bounds=(1e-2, 1e2), nu=2.5)
            + WhiteKernel(1e-6, (1e-10, 1e-2)))


def fit_gp(u: np.ndarray, y: np.ndarray, kernel=None, seed: int = 0, optimise: bool = True):
    """A ``GaussianProcessRegressor`` of y on the unit-cube points u (n, k), finite y only; ``kernel``
    (a fitted one, to warm-start a refit, or kept as it is with ``optimise=False``) or the default of
    :func:`_kernel` (optimised from two starts)."""
    from sklearn.gaussian_process import GaussianProcessRegressor

    ok = np.isfinite(y)
    gp = GaussianProcessRegressor(kernel=_kernel(u.shape[1]) if kernel is None else kernel, normalize_y=True,
                                  n_restarts_optimizer=1 if kernel is None else 0, random_state=seed,
                                  optimizer="fmin_l_bfgs_b" if optimise else None)
    from sklearn.exceptions import ConvergenceWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gp.fit(u[ok], y[ok])
    return gp


def length_scales(gp) -> np.ndarray:
    """The fitted Matérn length scales (k,) in quantile units."""
    return np.atleast_1d(np.asarray(gp.kernel_.k1.k2.length_scale, float))


def p_valid(gp, u: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(μ, σ, P(d ≤ ε)) of the metamodel at u."""
    mu, sd = gp.predict(u, return_std=True)
    sd = np.maximum(sd, 1e-12)
    return mu, sd, scipy.stats.norm.cdf((eps - mu) / sd)


def _pick(scores: Mapping[Any, np.ndarray], u: np.ndarray, n: int, radius: float) -> np.ndarray:
    """Indices of up to ``n`` rows of ``u`` with the largest scores, in turn over the keys (the key with
    the most uncertain point first), none closer than ``radius`` to another."""
    orders = {k: np.argsort(-s) for k, s in scores.items() if s.max() > 1e-3}
    keys = sorted(orders, key=lambda k: -scores[k].max())
    ptr = dict.fromkeys(keys, 0)
    chosen: list[int] = []
    while len(chosen) < n and keys:
        for k in list(keys):
            order, s = orders[k], scores[k]
            while ptr[k] < order.size:
                i = order[ptr[k]]
                ptr[k] += 1
                if s[i] <= 1e-3:
                    ptr[k] = order.size
                    break
                if not chosen or np.min(np.linalg.norm(u[chosen] - u[i], axis=1)) >= radius:
                    chosen.append(int(i))
                    break
            if ptr[k] >= order.size:
                keys.remove(k)
            if len(chosen) >= n:
                break
    return np.array(chosen, int)


def gp_validity_domain(distributions: Mapping[str, Any], evaluate: EvaluateD, eps: Mapping[Any, float], *,
                       n_initial: int | None = None, n_holdout: int | None = None, rounds: int = 3,
                       n_add: int | None = None, n_mc: int = 4096, level: float = 0.9,
                       seed: int = 0) -> dict[Any, dict[str, Any]]:
    """``{key: {"valid_share", "p_valid_share", "share_bounds", "expected_share", "mc_se", "level",
    "holdout": {"runs", "rmse", "max_abs_error", "error_below_epsilon", "misclassified_share"},
    "length_scales": {parameter: ℓ}, "map_parameters", "runs", "fit_runs", "rounds", "nonfinite",
    "method", "epsilon", "map"}}`` for every key of ``eps``; ``evaluate(samples)`` returns d at the
    parameter values ``samples`` (``{parameter: (n,)}``) for every key (one batch). Defaults scale with
    the number k of parameters: ``n_initial`` 32·k (rounded up to a power of 2), ``n_holdout`` 16·k,
    ``n_add`` 8·k. ``map``: the figure's grid (not for results.json)."""
    names = list(distributions)
    k = len(names)
    if k < 2:
        raise ParameterError("uncertain", names, "the metamodel is for two or more uncertain parameters")
    if not 0.5 < level < 1:
        raise ParameterError("level", level, "must lie in (0.5, 1)")
    n_initial = 2 ** math.ceil(math.log2(32 * k)) if n_initial is None else int(n_initial)
    n_holdout = 16 * k if n_holdout is None else int(n_holdout)
    n_add = 8 * k if n_add is None else int(n_add)
    keys = list(eps)

    def run(u: np.ndarray) -> dict[Any, np.ndarray]:
        out = evaluate(to_parameters(u, distributions))
        return {key: np.asarray(out[key], float).reshape(-1) for key in keys}

    from scipy.stats import qmc

    u_fit = qmc.Sobol(k, scramble=True, seed=seed).random(n_initial)
    u_hold = qmc.LatinHypercube(k, seed=seed + 1).random(n_holdout)
    u_mc = qmc.Sobol(k, scramble=True, seed=seed + 2).random(n_mc)
    d_fit = run(u_fit)
    d_hold = run(u_hold)
    gps = {key: fit_gp(u_fit, d_fit[key], seed=seed) for key in keys}
    history: list[dict[str, Any]] = []
    refitted = False
    for _ in range(int(rounds)):
        probs = {key: p_valid(gps[key], u_mc, eps[key])[2] for key in keys}
        scores = {key: p * (1 - p) for key, p in probs.items()}
        new = _pick(scores, u_mc, n_add, radius=0.5 / n_add ** (1 / k) / 2)
        undecided = {key: float(np.mean((p > 1 - level) & (p < level))) for key, p in probs.items()}
        history.append({"runs_added": int(new.size), "undecided_share_before": undecided})
        if not new.size:
            break
        u_new = u_mc[new]
        d_new = run(u_new)
        u_fit = np.vstack([u_fit, u_new])
        d_fit = {key: np.concatenate([d_fit[key], d_new[key]]) for key in keys}
        # between rounds the hyper-parameters are kept (the cost is their optimisation); re-optimised last
        gps = {key: fit_gp(u_fit, d_fit[key], kernel=gps[key].kernel_, seed=seed, optimise=False)
               for key in keys}
        refitted = True
    if refitted:
        gps = {key: fit_gp(u_fit, d_fit[key], kernel=gps[key].kernel_, seed=seed) for key in keys}
    method = METHOD.format(fit=u_fit.shape[0], n0=n_initial, rounds=int(rounds), add=n_add, mc=n_mc,
                           holdout=n_holdout)
    out = {}
    for key in keys:
        gp, e = gps[key], float(eps[key])
        mu, _, p = p_valid(gp, u_mc, e)
        share = float(np.mean(mu <= e))
        ell = length_scales(gp)
        top = [names[i] for i in np.argsort(ell, kind="stable")[:2]]
        out[key] = {
            "valid_share": share,
            "p_valid_share": float(np.mean(p >= level)),
            "share_bounds": [float(np.mean(p >= level)), float(np.mean(p > 1 - level))],
            "expected_share": float(np.mean(p)),
            "mc_se": math.sqrt(max(share * (1 - share), 0.25 / n_mc) / n_mc),
            "level": level,
            "holdout": _holdout(gp, u_hold, d_hold[key], e),
            "length_scales": {n: float(v) for n, v in zip(names, ell, strict=True)},
            "map_parameters": top,
            "parameters": names,
            "runs": int(u_fit.shape[0] + n_holdout),
            "fit_runs": int(u_fit.shape[0]),
            "rounds": [{"runs_added": h["runs_added"],
                        "undecided_share_before": h["undecided_share_before"][key]} for h in history],
            "nonfinite": int((~np.isfinite(d_fit[key])).sum()),
            "method": method,
            "epsilon": e,
            "map": _map(gp, distributions, top, u_fit, e),
        }
    return out


def _holdout(gp, u: np.ndarray, d: np.ndarray, eps: float) -> dict[str, Any]:
    ok = np.isfinite(d)
    if not ok.any():
        return {"runs": int(d.size), "rmse": None, "max_abs_error": None, "error_below_epsilon": None,
                "misclassified_share": None, "nonfinite": int(d.size)}
    mu = gp.predict(u[ok])
    err = mu - d[ok]
    worst = float(np.max(np.abs(err)))
    return {"runs": int(d.size), "rmse": float(np.sqrt(np.mean(err ** 2))), "max_abs_error": worst,
            "error_below_epsilon": bool(worst < eps),
            "misclassified_share": float(np.mean((mu <= eps) != (d[ok] <= eps))),
            "nonfinite": int((~ok).sum())}


def _map(gp, distributions: Mapping[str, Any], top: list[str], u_fit: np.ndarray, eps: float) -> dict:
    """μ and P(d ≤ ε) on a grid of the two ``top`` parameters' quantiles, the others at their medians;
    axes and fitted points in the parameters' own values."""
    names = list(distributions)
    i, j = names.index(top[0]), names.index(top[1])
    q = np.linspace(0.0, 1.0, MAP_GRID)
    qa, qb = np.meshgrid(q, q)                        # rows: the second parameter
    u = np.full((qa.size, len(names)), 0.5)
    u[:, i], u[:, j] = qa.ravel(), qb.ravel()
    mu, _, p = p_valid(gp, u, eps)
    values = to_parameters(u, distributions)
    fitted = to_parameters(u_fit, distributions)
    return {"parameters": top, "x": values[top[0]][:MAP_GRID], "y": values[top[1]][::MAP_GRID],
            "mean": mu.reshape(qa.shape), "p": p.reshape(qa.shape), "eps": eps,
            "points": (fitted[top[0]], fitted[top[1]]),
            "fixed": {n: float(distributions[n].ppf(0.5)) for n in names if n not in top}}


def study_metamodel_domain(study, **kwargs) -> dict[str, dict[str, dict]]:
    """``{TC: {metric: record}}`` of :func:`gp_validity_domain` for a study with two or more uncertain
    parameters, through the campaign's own runner (:func:`~bayesval.study.sensitivity.study_evaluator`;
    seed: the study's)."""
    from bayesval.study.sensitivity import study_distributions, study_evaluator

    evaluate_all = study_evaluator(study)
    tcs, metrics, eps = study.test_case_names, study.metric_keys, study.epsilon

    def evaluate(samples):
        out = evaluate_all(samples)
        return {(tc, m): out[("d", tc, m)] for tc in tcs for m in metrics}

    kwargs.setdefault("seed", int(study.spec.seed))
    found = gp_validity_domain(study_distributions(study), evaluate,
                               {(tc, m): eps[m] for tc in tcs for m in metrics}, **kwargs)
    out: dict[str, dict[str, dict]] = {tc: {} for tc in tcs}
    for (tc, m), rec in found.items():
        out[tc][m] = rec
    return out
