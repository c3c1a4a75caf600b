"""Speed of the exact model comparison with the fast log-likelihoods against the reference loglike.

For the thesis's families (beta, laplace_asymmetric, pareto, skewnorm, triang, t) at N = 1000,
``model_comparison`` (split evidence over [0, ε] and [ε, 1]) from a cold start (a fresh family
object, so no cached marginal), once with ``Family.loglike_function`` as the families define it and
once forced to the reference closure over ``Family.loglike`` (scipy ``logpdf``), in the same run.
Reports seconds for both, their ratio, and the difference in log10 B01 (the two must agree).
"""

from __future__ import annotations

import time

import numpy as np
from scipy import stats

from bayesval.hypothesis.model_comparison import model_comparison
from bayesval.likelihood.base import Family
from bayesval.likelihood.families import FAMILIES, sum_log1p_square, sum_log_ndtr

N = 1000
CASES = {   # family: (data generator, ε) — data shaped like the thesis's relative differences
    "beta": (lambda r: stats.beta.rvs(3.0, 80.0, size=N, random_state=r), 0.06),
    "laplace_asymmetric": (lambda r: np.abs(stats.laplace_asymmetric.rvs(1.3, loc=0.02, scale=0.005, size=N,
                                                                         random_state=r)), 0.03),
    "pareto": (lambda r: stats.pareto.rvs(5.0, scale=0.01, size=N, random_state=r), 0.06),
    "skewnorm": (lambda r: np.abs(stats.skewnorm.rvs(4.0, loc=0.01, scale=0.01, size=N,
                                                     random_state=r)), 0.03),
    "triang": (lambda r: stats.triang.rvs(0.05, size=N, random_state=r), 0.08),
    "t": (lambda r: np.abs(stats.t.rvs(5.0, loc=0.04, scale=0.005, size=N, random_state=r)), 0.06),
}


def _reference(family: Family) -> Family:
    """A fresh instance of the family whose loglike_function is the default closure over loglike."""
    cls = type(family)
    return type(f"Reference{cls.__name__}", (cls,), {"loglike_function": Family.loglike_function})()


def _timed(family: Family, y: np.ndarray, eps: float):
    t0 = time.perf_counter()
    res = model_comparison(y, family, eps)
    return time.perf_counter() - t0, res.log10_bf01


def main() -> dict:
    out: dict = {"N": N, "families": {}}
    rng = np.random.default_rng(20261214)
    data = {name: gen(rng) for name, (gen, _) in CASES.items()}
    t0 = time.perf_counter()                                           # warm imports and the
    _timed(type(FAMILIES["norm"])(), data["beta"], 0.06)              # compiled kernels (loaded
    sum_log_ndtr(data["beta"], 0.0, 1.0)                               # from numba's cache)
    sum_log1p_square(data["beta"], 0.0, 1.0)
    out["warm_up_s"] = time.perf_counter() - t0
    total_fast = total_ref = 0.0
    for name, (_, eps) in CASES.items():
        y = data[name]
        t_fast, bf_fast = _timed(type(FAMILIES[name])(), y, eps)
        t_ref, bf_ref = _timed(_reference(FAMILIES[name]), y, eps)
        total_fast += t_fast
        total_ref += t_ref
        out["families"][name] = {"eps": eps, "fast_s": t_fast, "reference_s": t_ref,
                                 "speedup": t_ref / t_fast, "log10_bf01": bf_fast,
                                 "log10_bf01_difference": abs(bf_fast - bf_ref)}
        print(f"{name:20s} fast {t_fast:7.3f} s  reference {t_ref:7.3f} s  ×{t_ref / t_fast:6.1f}  "
              f"log10 B01 {bf_fast:10.4f} (Δ {abs(bf_fast - bf_ref):.1e})", flush=True)
    out["total_fast_s"] = total_fast
    out["total_reference_s"] = total_ref
    out["speedup"] = total_ref / total_fast
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(main(), indent=2, default=float))
