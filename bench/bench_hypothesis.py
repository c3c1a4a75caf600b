"""Speed of the hypothesis tests against the thesis stack, on the same data in the same run.

* parameter estimation runs its default path: quadrature for every thesis family, nuisance
  parameters included (``pe_methods_24`` counts the methods used), so no NUTS compile is timed;
* one metric (beta, N = 1000): parameter estimation + model comparison + PPC, warm (after a first
  call), against the thesis stack: PyMC's default NUTS for PE, the categorical model-index model for
  MC, ``pm.sample_posterior_predictive`` for the PPC;
* the default study's shape: 24 synthetic datasets (8 metrics × 3 test cases) with the families of
  Tables 5.3/5.8/5.12 and ε of Table 5.4, in a fresh process (imports and compilation included);
  the thesis stack on a subset (it takes minutes per dataset), extrapolated per dataset.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from scipy import stats

HERE = Path(__file__).resolve().parent
N = 1000
EPS = [0.06, 0.06, 0.03, 0.06, 0.03, 0.03, 0.08, 0.06]          # Table 5.4
FAMILIES = {                                                      # Tables 5.3, 5.8, 5.12
    "TC1": ["beta", "beta", "beta", "beta", "laplace_asymmetric", "laplace_asymmetric", "beta", "beta"],
    "TC2": ["pareto", "pareto", "beta", "pareto", "laplace_asymmetric", "skewnorm", "triang", "t"],
    "TC3": ["beta", "beta", "beta", "beta", "laplace_asymmetric", "laplace_asymmetric", "skewnorm", "beta"],
}
GENERATORS = {
    "beta": lambda r, k: stats.beta.rvs(3.0, 90.0 - 10 * k, size=N, random_state=r),
    "laplace_asymmetric": lambda r, k: np.abs(stats.laplace_asymmetric.rvs(1.3, loc=0.02, scale=0.005,
                                                                            size=N, random_state=r)),
    "pareto": lambda r, k: stats.pareto.rvs(4.0 + k, scale=0.01, size=N, random_state=r),
    "skewnorm": lambda r, k: np.abs(stats.skewnorm.rvs(4.0, loc=0.01, scale=0.01, size=N, random_state=r)),
    "triang": lambda r, k: stats.triang.rvs(0.05, size=N, random_state=r),
    "t": lambda r, k: np.abs(stats.t.rvs(5.0, loc=0.04, scale=0.005, size=N, random_state=r)),
}


def datasets(seed: int = 20260101):
    rng = np.random.default_rng(seed)
    out = []
    for tc, fams in FAMILIES.items():
        for k, (fam, eps) in enumerate(zip(fams, EPS, strict=True)):
            out.append((f"{tc}/m{k}", fam, eps, GENERATORS[fam](rng, k % 3)))
    return out


def ours(y, family, eps, seed=0):
    from bayesval.hypothesis import model_comparison, parameter_estimation, posterior_predictive_check

    pe = parameter_estimation(y, family, eps, random_seed=seed)
    mc = model_comparison(y, family, eps)
    ppc = posterior_predictive_check(y, family, pe, random_seed=seed)
    return pe, mc, ppc


def thesis_stack(y, family, eps, seed=0):
    """PE with PyMC's default NUTS, MC with the model-index model, PPC with sample_posterior_predictive."""
    import arviz as az
    import pymc as pm

    from bayesval.hypothesis.model_comparison import build_model_index
    from bayesval.likelihood.families import get_family

    fam = get_family(family)
    with pm.Model():
        theta = pm.Uniform("theta", 0.0, 1.0)
        nuisance = {n: p.pymc(n) for n, p in fam.nuisance_priors(y).items()}
        fam.pymc_dist("y_obs", theta, nuisance, fam.constants(y), observed=y)
        idata = pm.sample(random_seed=seed, progressbar=False)
        pm.sample_posterior_predictive(idata, progressbar=False, extend_inferencedata=True, random_seed=seed)
    hdi = az.hdi(idata.posterior["theta"].values.ravel(), hdi_prob=0.95)
    model, _ = build_model_index(fam, y, eps)
    with model:
        mi = pm.sample(random_seed=seed, progressbar=False)
    p0 = float((mi.posterior["m"].values == 0).mean())
    return hdi, p0


def _fresh_process_24() -> dict:
    code = (
        "import time; t0 = time.perf_counter()\n"
        f"import sys; sys.path.insert(0, {str(HERE)!r})\n"
        "import bench_hypothesis as b, json\n"
        "rows = []\n"
        "for name, fam, eps, y in b.datasets():\n"
        "    t = time.perf_counter(); pe, mc, ppc = b.ours(y, fam, eps)\n"
        "    rows.append(dict(name=name, family=fam, seconds=time.perf_counter() - t, pe=pe.decision,\n"
        "                     pe_method=pe.method, mc=mc.decision, log10_bf01=mc.log10_bf01,\n"
        "                     log10_bf01_error=mc.log10_bf01_error, biased=ppc.biased,\n"
        "                     warnings=len(pe.warnings) + len(mc.warnings)))\n"
        "print(json.dumps(dict(total=time.perf_counter() - t0, rows=rows)))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> dict:
    import warnings

    warnings.filterwarnings("ignore")
    import logging

    logging.getLogger("pymc").setLevel(logging.ERROR)
    data = datasets()
    name, fam, eps, y = data[0]                                   # TC1 peak yaw rate: beta
    from bayesval.hypothesis import marginal

    ours(y, fam, eps)                                             # warm-up (imports, first compiles)
    reps = 3
    ours_one = 0.0
    for _ in range(reps):                                         # warm, but no cached integrals
        marginal._SPLIT_CACHE.clear()
        marginal._MODEL_CACHE.clear()
        t = time.perf_counter()
        ours(y, fam, eps)
        ours_one += (time.perf_counter() - t) / reps
    t = time.perf_counter()
    thesis_stack(y, fam, eps)
    thesis_one = time.perf_counter() - t

    fresh = _fresh_process_24()
    subset = [data[0], data[4], data[13]]                         # beta, asymmetric Laplace, skew normal
    t = time.perf_counter()
    for _, f, e, yy in subset:
        thesis_stack(yy, f, e)
    thesis_per_dataset = (time.perf_counter() - t) / len(subset)
    names = {s[0] for s in subset}
    ours_subset = sum(r["seconds"] for r in fresh["rows"] if r["name"] in names) / len(subset)
    return {
        "one_metric_warm_seconds": ours_one,
        "one_metric_thesis_stack_seconds": thesis_one,
        "one_metric_speedup": thesis_one / ours_one,
        "fresh_process_24_datasets_seconds": fresh["total"],
        "thesis_stack_seconds_per_dataset_on_subset": thesis_per_dataset,
        "thesis_stack_24_datasets_extrapolated_seconds": 24 * thesis_per_dataset,
        "speedup_24_vs_extrapolated_thesis_stack": 24 * thesis_per_dataset / fresh["total"],
        "ours_seconds_per_dataset_on_subset_in_fresh_run": ours_subset,
        "subset": [s[0] + ":" + s[1] for s in subset],
        "pe_methods_24": {m: sum(r["pe_method"] == m for r in fresh["rows"])
                          for m in sorted({r["pe_method"] for r in fresh["rows"]})},
        "per_dataset": fresh["rows"],
        "targets": {"one_metric_warm_seconds": 2.0, "fresh_process_24_datasets_seconds": 20.0,
                    "speedup": 6.0},
    }


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
