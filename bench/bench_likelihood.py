"""Likelihood ranking of all 24 families (N = 1000) against the ``fitter`` package on the same data
in the same run: wall time per metric (data set), the speed ratio, and whether both pick the same
top family by SSE (fitter: 100 bins, the same 24 scipy distributions, default ``scipy fit`` with
every parameter free, run serially so the two timings use the same single core).

Data sets imitate relative differences of three metrics (shapes reported in the thesis, §5.3–5.5).
"""

from __future__ import annotations

import logging
import time

import numpy as np
from scipy import stats

from bayesval.likelihood.families import FAMILIES
from bayesval.likelihood.ranking import rank_families

N = 1000
DATASETS = {
    "beta_like": stats.beta(1.5, 30.0),
    "laplace_asymmetric_like": stats.laplace_asymmetric(0.6, loc=0.03, scale=0.006),
    "pareto_like": stats.pareto(4.0, scale=0.02),
}


def _fitter_ranking(y: np.ndarray) -> tuple[float, float, str, dict]:
    from fitter import Fitter

    logging.getLogger("fitter").setLevel(logging.ERROR)
    t0, c0 = time.perf_counter(), time.process_time()
    f = Fitter(y, bins=100, distributions=list(FAMILIES), timeout=30)
    f.fit(max_workers=1, prefer="threads")
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    errors = f.df_errors["sumsquare_error"].astype(float)
    return seconds, cpu, str(errors.idxmin()), errors.sort_values().head(3).to_dict()


def main() -> dict:
    out: dict = {"n": N, "families": len(FAMILIES), "datasets": {}}
    warm = stats.beta(2, 5).rvs(size=200, random_state=np.random.default_rng(0))
    rank_families(warm)                               # warm-up: first-call imports and caches
    _fitter_ranking(warm)
    for i, (name, dist) in enumerate(DATASETS.items()):
        y = dist.rvs(size=N, random_state=np.random.default_rng(100 + i))
        t0, c0 = time.perf_counter(), time.process_time()
        ranking = rank_families(y, by="sse")
        ours, ours_cpu = time.perf_counter() - t0, time.process_time() - c0
        fitter_seconds, fitter_cpu, fitter_top, fitter_top3 = _fitter_ranking(y)
        ties = {r.family for r in ranking.ranked if r.sse_tie} | {ranking.best.family}
        out["datasets"][name] = {
            "bayesval_seconds": ours,
            "fitter_seconds": fitter_seconds,
            "speedup": fitter_seconds / ours,
            "bayesval_cpu_seconds": ours_cpu,
            "fitter_cpu_seconds": fitter_cpu,
            "cpu_speedup": fitter_cpu / ours_cpu,
            "bayesval_top_sse": ranking.best.family,
            "bayesval_top3_sse": [r.family for r in ranking.rows[:3]],
            "bayesval_sse_near_ties": sorted(ties),
            "fitter_top_sse": fitter_top,
            "fitter_top3_sse": fitter_top3,
            "same_top": ranking.best.family == fitter_top,
            "fitter_top_within_near_tie": fitter_top in ties,
            "skipped": {r.family: r.skipped for r in ranking.skipped},
            "slowest_fits": sorted(((r.family, round(r.fit_seconds, 4)) for r in ranking.rows),
                                   key=lambda t: -t[1])[:4],
        }
    times = [d["bayesval_seconds"] for d in out["datasets"].values()]
    out["max_seconds_per_metric"] = max(times)
    out["min_speedup"] = min(d["speedup"] for d in out["datasets"].values())
    out["min_cpu_speedup"] = min(d["cpu_speedup"] for d in out["datasets"].values())
    out["all_same_top"] = all(d["same_top"] for d in out["datasets"].values())
    out["target"] = "≤ 1 s per metric and ≥ 5× faster than fitter, same top family by SSE"
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(main(), indent=2, default=float))
