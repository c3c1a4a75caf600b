"""Speed and numbers of the hypothesis tests on the default study's 24 datasets, before and after.

For each dataset of ``tests/data/demo_d.npz`` with its study family (``tests/data/demo_summary.json``)
and its ε (the study file), "the analysis of one dataset": parameter estimation, model comparison
at ε, the ε scan of the report (``EPS_SCAN_FACTORS`` × ε) and the posterior predictive check. The
current tree shares one :class:`~bayesval.hypothesis.DatasetEvidence` between the first three and
asks for the whole ε grid first, so that every integral is refined in the same pass.

The baseline is the source tree of another revision (default: the last one with the former
``hypothesis/marginal.py``), exported with ``git archive``; baseline and current run in fresh
processes with the study workers' single-threaded libraries, alternated ``REPEATS`` times in the
same session, and the report gives the ratio of the median wall and CPU times per dataset (ratios,
because the machine is shared). It also lists every
number of the demo summary
that moves by more than 1e-9 (HDI bounds, P(θ ≤ ε | y), log10 B01 and decisions) with the new error
estimate next to it.

``python bench/bench_hypothesis.py [--baseline REV] [--thesis]``; ``--thesis`` adds the former
comparison against the thesis stack (PyMC NUTS and the model-index model; minutes per dataset).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
DATA = ROOT / "tests" / "data"
STUDY = ROOT / "src" / "bayesval" / "studies" / "thesis_90deg_turn.toml"
EPS_SCAN_FACTORS = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 4.0)
REPEATS = 3
CHANGE = 1e-9
#: the environment of the study's analysis workers (bayesval.parallel): single-threaded libraries
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "NUMBA_NUM_THREADS": "1"}

WORKER = r'''
import json, sys, time, warnings
import numpy as np
warnings.filterwarnings("ignore")
t_start = time.perf_counter()
from bayesval import hypothesis as H
cases = json.loads(sys.argv[1])
data = np.load(sys.argv[2])

def analyse(y, family, eps, grid):
    if hasattr(H, "DatasetEvidence"):      # one evidence object; the whole ε grid first, in one pass
        kw = {"evidence": H.DatasetEvidence(y, family)}
        scan = H.model_comparison_scan(y, family, grid, **kw)
        pe = H.parameter_estimation(y, family, eps, random_seed=0, **kw)
        mc = H.model_comparison(y, family, eps, **kw)
    else:
        pe = H.parameter_estimation(y, family, eps, random_seed=0)
        mc = H.model_comparison(y, family, eps)
        scan = H.model_comparison_scan(y, family, grid)
    ppc = H.posterior_predictive_check(y, family, pe, random_seed=0)
    return pe, mc, scan, ppc

# imports and compilation, on data of none of the datasets (the baseline caches results by data)
for fam in sorted({c["family"] for c in cases}):
    c = next(c for c in cases if c["family"] == fam)
    analyse(data[c["key"]] * (1.0 + 1e-6), fam, c["eps"], c["grid"])
rows = []
for c in cases:
    y = data[c["key"]]
    t, cpu = time.perf_counter(), time.process_time()
    pe, mc, scan, ppc = analyse(y, c["family"], c["eps"], c["grid"])
    rows.append(dict(key=c["key"], seconds=time.perf_counter() - t, cpu_seconds=time.process_time() - cpu,
                     hdi=list(pe.hdi), hdi_error=list(pe.hdi_mcse),
                     p_h0=pe.p_h0, p_h0_error=getattr(pe, "p_h0_error", None), pe=pe.decision,
                     log10_bf01=mc.log10_bf01, log10_bf01_error=mc.log10_bf01_error, mc=mc.decision,
                     numerical=[getattr(pe, "numerical", None), getattr(mc, "numerical", None)],
                     knife_edge=getattr(pe, "knife_edge", None), scan=[r.log10_bf01 for r in scan]))
print(json.dumps(dict(total=time.perf_counter() - t_start, rows=rows)))
'''


def cases() -> list[dict]:
    """The 24 datasets with their study family and ε (and the ε grid of the report's scan)."""
    summary = json.loads((DATA / "demo_summary.json").read_text())
    eps = {k: v["epsilon"] for k, v in tomllib.loads(STUDY.read_text())["metrics"].items()}
    out = []
    for tc, doc in summary.items():
        for metric, m in doc["metrics"].items():
            e = eps[metric]
            grid = sorted({round(min(max(f * e, 1e-4), 0.999), 6) for f in EPS_SCAN_FACTORS})
            out.append(dict(key=f"{tc}/{metric}", family=m["family"], eps=e, grid=grid, summary=m))
    return out


def baseline_revision() -> str:
    """The last revision with the former ``hypothesis/marginal.py``: HEAD while it still has it, else
    the parent of the commit that removed it."""
    path = "src/bayesval/hypothesis/marginal.py"
    has = subprocess.run(["git", "cat-file", "-e", f"HEAD:{path}"], cwd=ROOT, capture_output=True)
    if has.returncode == 0:
        return "HEAD"
    last = subprocess.run(["git", "rev-list", "-1", "HEAD", "--", path], cwd=ROOT, capture_output=True,
                          text=True, check=True).stdout.strip()
    return f"{last}^"


def export(rev: str, dest: Path) -> Path:
    """The ``src`` tree of revision ``rev`` under ``dest``."""
    archive = dest / "src.tar"
    with archive.open("wb") as fh:
        subprocess.run(["git", "archive", rev, "src"], cwd=ROOT, stdout=fh, check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(dest, filter="data")
    return dest / "src"


def run(src: Path, todo: list[dict]) -> dict:
    payload = json.dumps([{k: c[k] for k in ("key", "family", "eps", "grid")} for c in todo])
    env = dict(os.environ, PYTHONPATH=str(src), **WORKER_ENV)
    res = subprocess.run([sys.executable, "-c", WORKER, payload, str(DATA / "demo_d.npz")], env=env,
                         capture_output=True, text=True, check=True, cwd=tempfile.gettempdir())
    return json.loads(res.stdout.strip().splitlines()[-1])


def changes(todo: list[dict], rows: list[dict]) -> list[dict]:
    """Every number of the demo summary that moves by more than CHANGE, with the new error estimate."""
    out = []
    for c, r in zip(todo, rows, strict=True):
        s = c["summary"]
        pairs = [("hdi[0]", s["hdi"][0], r["hdi"][0], r["hdi_error"][0]),
                 ("hdi[1]", s["hdi"][1], r["hdi"][1], r["hdi_error"][1]),
                 ("p_h0", s["p_h0"], r["p_h0"], r["p_h0_error"]),
                 ("log10_bf01", s["log10_bf01"], r["log10_bf01"], r["log10_bf01_error"])]
        for name, old, new, err in pairs:
            if old is None or new is None:
                continue
            if abs(new - old) > CHANGE:
                out.append(dict(key=c["key"], family=c["family"], quantity=name, before=old, after=new,
                                change=new - old, error_estimate=err,
                                within_error=None if err is None else abs(new - old) <= err))
        decisions = (("pe_decision", s["pe_decision"], r["pe"]), ("mc_decision", s["mc_decision"], r["mc"]))
        for name, old, new in decisions:
            if old != new:
                out.append(dict(key=c["key"], family=c["family"], quantity=name, before=old, after=new))
    return out


def before_after(rev: str | None = None) -> dict:
    todo = cases()
    rev = rev or baseline_revision()
    with tempfile.TemporaryDirectory(prefix="bench-hypothesis-") as tmp:
        base_src = export(rev, Path(tmp))
        times: dict[str, list[dict]] = {"baseline": [], "current": []}
        for _ in range(REPEATS):
            times["baseline"].append(run(base_src, todo))
            times["current"].append(run(ROOT / "src", todo))
    per: dict[str, dict[str, list[float]]] = {}
    for which, runs in times.items():
        per[which] = {unit: [statistics.median(r["rows"][i][unit] for r in runs) for i in range(len(todo))]
                      for unit in ("seconds", "cpu_seconds")}
    rows = times["current"][-1]["rows"]
    base, cur = per["baseline"], per["current"]
    return {
        "baseline_revision": rev,
        "repeats": REPEATS,
        "datasets": len(todo),
        "baseline_seconds_24": sum(base["seconds"]),
        "current_seconds_24": sum(cur["seconds"]),
        "ratio_current_over_baseline": sum(cur["seconds"]) / sum(base["seconds"]),
        "baseline_cpu_seconds_24": sum(base["cpu_seconds"]),
        "current_cpu_seconds_24": sum(cur["cpu_seconds"]),
        "cpu_ratio_current_over_baseline": sum(cur["cpu_seconds"]) / sum(base["cpu_seconds"]),
        "per_dataset": [dict(key=c["key"], family=c["family"], baseline=b, current=n, ratio=n / b,
                             baseline_cpu=bc, current_cpu=nc, cpu_ratio=nc / bc)
                        for c, b, n, bc, nc in zip(todo, base["seconds"], cur["seconds"], base["cpu_seconds"],
                                                   cur["cpu_seconds"], strict=True)],
        "numerical_failures": [r["key"] for r in rows if "failed" in (r["numerical"] or [])],
        "knife_edges": [r["key"] for r in rows if r["knife_edge"]],
        "changes_vs_demo_summary": changes(todo, rows),
    }


# ------------------------------------------------------------------------------------------------
# the thesis stack (optional): PyMC's default NUTS for PE, the model-index model for MC
# ------------------------------------------------------------------------------------------------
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


def against_thesis_stack(current_rows: list[dict]) -> dict:
    import logging
    import warnings

    warnings.filterwarnings("ignore")
    logging.getLogger("pymc").setLevel(logging.ERROR)
    data = np.load(DATA / "demo_d.npz")
    todo = cases()
    subset = [todo[0], todo[4], todo[14]]
    t = time.perf_counter()
    for c in subset:
        thesis_stack(data[c["key"]], c["family"], c["eps"])
    per = (time.perf_counter() - t) / len(subset)
    ours = statistics.mean(r["seconds"] for r in current_rows if r["key"] in {c["key"] for c in subset})
    return {"subset": [c["key"] + ":" + c["family"] for c in subset], "thesis_stack_seconds_per_dataset": per,
            "current_seconds_per_dataset": ours, "speedup": per / ours}


def main(argv: list[str] | None = None) -> dict:
    argv = sys.argv[1:] if argv is None else argv
    rev = argv[argv.index("--baseline") + 1] if "--baseline" in argv else None
    out = before_after(rev)
    if "--thesis" in argv:
        out["thesis_stack"] = against_thesis_stack(
            [dict(key=p["key"], seconds=p["current"]) for p in out["per_dataset"]])
    return out


if __name__ == "__main__":
    print(json.dumps(main(), indent=2, default=float))
