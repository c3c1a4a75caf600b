"""Speed of the hypotheses on functionals against today's location-only analysis, in the same run,
and the evidence weights of family averaging beside ArviZ's PSIS-LOO stacking weights.

* baseline: parameter estimation + model comparison on θ_l for the demo's chosen family, warm
  (imports and compilation done), each call with its own quadrature;
* Bayesian bootstrap (family "none"), 4000 draws, n = 1000, per functional (target ≤ 50 ms);
* one family (the demo's), per functional; family averaging over the top 5 (target ≤ 1 s per
  metric warm), the ranking given (the study ranks anyway) and timed apart;
* stacking: for a few demo datasets, the top-5 families' evidence weights beside
  ``az.compare(..., method="stacking")`` and pseudo-BMA weights from their pointwise log-likelihood
  at 1000 joint posterior draws (PSIS-LOO; Yao, Vehtari, Simpson & Gelman 2018).

Datasets: the default study's d (tests/data/demo_d.npz) with the limits ε of Table 5.4.
"""

from __future__ import annotations

import json
import statistics
import time
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DEMO = HERE.parent / "tests" / "data"
EPS = {"peak_yaw_rate_tractor": 0.06, "peak_yaw_rate_trailer": 0.06, "peak_lat_acc_tractor": 0.03,
       "peak_lat_acc_trailer": 0.06, "rearward_amplification": 0.03, "rise_time_lat_acc_tractor": 0.03,
       "rise_time_lat_acc_trailer": 0.08, "peak_low_speed_offtracking": 0.06}           # Table 5.4
FUNCTIONALS = ["mean", "median", "quantile:0.95", "coverage"]
AVERAGED = ["TC1/peak_yaw_rate_tractor", "TC1/rise_time_lat_acc_tractor", "TC1/peak_low_speed_offtracking",
            "TC2/rise_time_lat_acc_trailer", "TC3/rise_time_lat_acc_tractor",
            "TC3/peak_low_speed_offtracking"]
STACKED = ["TC1/peak_low_speed_offtracking", "TC1/peak_yaw_rate_tractor", "TC2/rise_time_lat_acc_trailer",
           "TC3/rise_time_lat_acc_tractor"]


def _datasets() -> dict[str, tuple[np.ndarray, float, str]]:
    d = np.load(DEMO / "demo_d.npz")
    summary = json.loads((DEMO / "demo_summary.json").read_text())
    out = {}
    for key in (k for k in d.files if "/" in k):
        case, metric = key.split("/")
        out[key] = (d[key], EPS[metric], summary[case]["metrics"][metric]["family"])
    return out


def _timed(fn, reps: int = 1) -> float:
    """Mean wall time [s] of ``fn()``; every call integrates afresh (a call without a shared
    ``EvidenceSet`` builds its own quadrature: there are no module-level caches)."""
    total = 0.0
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        total += time.perf_counter() - t
    return total / reps


def _baseline(y, family, eps):
    from bayesval.hypothesis import model_comparison, parameter_estimation

    parameter_estimation(y, family, eps, random_seed=0)
    model_comparison(y, family, eps)


def _loglik_matrix(y, family, pe):
    """Pointwise log-likelihood (chain, draw, observation) at the joint posterior draws."""
    from bayesval.hypothesis.sampling import THETA
    from bayesval.likelihood.families import get_family

    fam = get_family(family)
    post = pe.idata.posterior
    theta = post[THETA].values
    nuisance = {k: post[k].values for k in fam.nuisance_priors(y) if k in post}
    native = fam.native(theta, nuisance, fam.constants(y))
    with np.errstate(all="ignore"):
        return fam.scipy_dist.logpdf(y[None, None, :],
                                     **{k: np.asarray(v)[..., None] for k, v in native.items()})


def _stacking(key, y, eps, ranking) -> dict:
    import arviz as az

    from bayesval.hypothesis import parameter_estimation
    from bayesval.hypothesis.averaging import averaged_functional

    avg = averaged_functional(y, "mean", eps, ranking=ranking, random_seed=0)
    idatas = {}
    for row in avg.families:
        pe = parameter_estimation(y, row.family, eps, draws=250, chains=4, random_seed=0)
        ll = _loglik_matrix(y, row.family, pe)
        idatas[row.family] = az.from_dict(posterior={"theta": pe.idata.posterior["theta"].values},
                                          log_likelihood={"y": ll})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        stack = az.compare(idatas, method="stacking")
        bma = az.compare(idatas, method="BB-pseudo-BMA", seed=0)
    return {"dataset": key, "families": [
        {"family": row.family, "log_evidence": row.log_evidence, "evidence_weight": row.weight,
         "stacking_weight": float(stack.loc[row.family, "weight"]),
         "pseudo_bma_weight": float(bma.loc[row.family, "weight"]),
         "elpd_loo": float(stack.loc[row.family, "elpd_loo"]),
         "pareto_k_warning": bool(stack.loc[row.family, "warning"])} for row in avg.families]}


def _family_seconds(family_functional, y, fam, f, eps) -> float | None:
    """Seconds of one family's functional, or None where the family does not define it (the mean of
    a Cauchy: the study passes over such a family too)."""
    from bayesval.errors import ParameterError

    try:
        return _timed(lambda: family_functional(y, fam, f, eps, random_seed=0))
    except ParameterError:
        return None


def main() -> dict:
    warnings.filterwarnings("ignore")
    from bayesval.hypothesis.averaging import averaged_functional
    from bayesval.hypothesis.bootstrap import bootstrap_functional
    from bayesval.hypothesis.functionals import family_functional
    from bayesval.likelihood.ranking import rank_families

    data = _datasets()
    y0, eps0, fam0 = data["TC1/peak_yaw_rate_tractor"]
    _baseline(y0, fam0, eps0)                                         # warm-up: imports, compilation
    for f in FUNCTIONALS:
        bootstrap_functional(y0, f, eps0, random_seed=0)
        _family_seconds(family_functional, y0, fam0, f, eps0)

    rows = []
    for key, (y, eps, fam) in data.items():
        row = {"dataset": key, "family": fam, "n": int(y.size),
               "baseline_location_seconds": _timed(lambda y=y, fam=fam, eps=eps: _baseline(y, fam, eps))}
        for f in FUNCTIONALS:
            row[f"bootstrap_{f}_seconds"] = _timed(
                lambda y=y, f=f, eps=eps: bootstrap_functional(y, f, eps, random_seed=0), reps=5)
            row[f"family_{f}_seconds"] = _family_seconds(family_functional, y, fam, f, eps)
        rows.append(row)

    averaged = []
    for key in AVERAGED:
        y, eps, fam = data[key]
        t = time.perf_counter()
        ranking = rank_families(y)
        rank_seconds = time.perf_counter() - t
        out = {"dataset": key, "ranking_seconds": rank_seconds,
               "baseline_location_seconds": _timed(lambda y=y, fam=fam, eps=eps: _baseline(y, fam, eps))}
        for f in ("mean", "coverage"):
            res = {}

            def run(y=y, f=f, eps=eps, ranking=ranking, res=res):
                res["r"] = averaged_functional(y, f, eps, ranking=ranking, random_seed=0)

            out[f"averaged_{f}_seconds"] = _timed(run)
            r = res["r"]
            out[f"averaged_{f}"] = {"decision_pe": r.decision_pe, "decision_mc": r.decision_mc,
                                    "p_h0": r.p_h0, "families": [x.to_dict() for x in r.families],
                                    "skipped": [n for n in r.notes if n.startswith("skipped")]}
        averaged.append(out)

    stacking = []
    for key in STACKED:
        y, eps, _ = data[key]
        stacking.append(_stacking(key, y, eps, rank_families(y)))

    def med(name, rs=rows):
        return statistics.median(r[name] for r in rs if r[name] is not None)

    base = med("baseline_location_seconds")
    summary = {"baseline_location_seconds_median": base}
    for f in FUNCTIONALS:
        summary[f"bootstrap_{f}_seconds_median"] = med(f"bootstrap_{f}_seconds")
        summary[f"bootstrap_{f}_over_baseline"] = med(f"bootstrap_{f}_seconds") / base
        summary[f"family_{f}_seconds_median"] = med(f"family_{f}_seconds")
        summary[f"family_{f}_over_baseline"] = med(f"family_{f}_seconds") / base
    abase = med("baseline_location_seconds", averaged)
    for f in ("mean", "coverage"):
        summary[f"averaged_{f}_seconds_median"] = med(f"averaged_{f}_seconds", averaged)
        summary[f"averaged_{f}_seconds_max"] = max(r[f"averaged_{f}_seconds"] for r in averaged)
        summary[f"averaged_{f}_over_baseline"] = med(f"averaged_{f}_seconds", averaged) / abase
    summary["ranking_seconds_median"] = med("ranking_seconds", averaged)
    return {"summary": summary,
            "targets": {"bootstrap_seconds_per_metric": 0.05, "averaged_seconds_per_metric_warm": 1.0},
            "per_dataset": rows, "averaged": averaged, "stacking": stacking}


if __name__ == "__main__":
    print(json.dumps(main(), indent=2, default=float))
