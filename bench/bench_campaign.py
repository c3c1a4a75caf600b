"""Benchmark of the Monte Carlo campaign (thesis §5.2: 1000 payload samples, TC1–TC3).

Measures, in one run:

- ``model_seconds_per_sample``: the bare models on one batch of 100 samples in this process (reference,
  three abstract test cases, metrics) — the baseline the campaign is compared against;
- the default study's campaign (1000 samples) wall time in this process (``workers=0``) and on a
  local Dask cluster of two worker processes (target ≤ 15 s on 2 cores), each as a ratio to the bare
  model cost of the same samples (the difference is storage, scheduling and start-up overhead);
- scaling at 100, 1000 and 10000 samples (in process): wall time, samples/s and the peak resident
  memory of the whole process tree (driver + workers), each in a fresh subprocess, so memory is
  flat in N if the chunks stream to disk.

``BENCH_CAMPAIGN_SIZES=100,1000`` limits the scaling points (e.g. while developing).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

import psutil

RUN = """
import json, sys, time
from bayesval.campaign import run_campaign
t = time.perf_counter()
ds = run_campaign(None, sys.argv[1], samples=int(sys.argv[2]), workers=int(sys.argv[3]), progress=False)
print(json.dumps({"seconds": time.perf_counter() - t, "n": int(ds.sizes["sample"]),
                  "excluded": int(((ds["flags"] & 3) != 0).sum())}))
"""


def _tree_rss(proc: psutil.Process) -> int:
    total = 0
    for p in [proc, *proc.children(recursive=True)]:
        try:
            total += p.memory_info().rss
        except psutil.Error:
            pass
    return total


def run_once(n: int, workers: int = 2) -> dict:
    """One campaign of the packaged study with ``n`` samples in a subprocess; wall time and peak RSS."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        proc = subprocess.Popen(
            [sys.executable, "-c", RUN, os.path.join(tmp, "out"), str(n), str(workers)],
            stdout=subprocess.PIPE,
            text=True,
        )
        ps = psutil.Process(proc.pid)
        peak = 0
        while proc.poll() is None:
            peak = max(peak, _tree_rss(ps))
            time.sleep(0.1)
        out = proc.stdout.read()
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            raise RuntimeError(f"campaign with {n} samples failed (exit {proc.returncode})")
        res = json.loads(out.strip().splitlines()[-1])
    return {
        "samples": n,
        "campaign_seconds": res["seconds"],
        "process_seconds": wall,
        "samples_per_second": n / res["seconds"],
        "peak_rss_mb": peak / 2**20,
        "excluded": res["excluded"],
    }


def model_baseline(n: int = 100) -> float:
    """Seconds per sample of the bare models (reference + 3 test cases + metrics), one batch, warm."""
    from bayesval.campaign import load_study
    from bayesval.campaign.runner import run_chunk

    study = load_study()
    run_chunk(study, 0, 4)  # compile / load caches
    t = time.perf_counter()
    run_chunk(study, 0, n)
    return (time.perf_counter() - t) / n


def main() -> dict:
    sizes = [int(s) for s in os.environ.get("BENCH_CAMPAIGN_SIZES", "100,1000,10000").split(",")]
    per_sample = model_baseline()
    default = {"in_process": run_once(1000, workers=0), "dask_2_processes": run_once(1000, workers=2)}
    scaling = [run_once(n, workers=0) for n in sizes]
    by_n = {r["samples"]: r for r in scaling}
    result: dict = {
        "model_seconds_per_sample": per_sample,
        "default_campaign": default,
        "default_campaign_target_seconds": 15.0,
        "scaling_mode": "in process (workers=0; the numba kernels use every core)",
        "scaling": scaling,
    }
    for mode, r in default.items():
        result[f"default_{mode}_vs_bare_models_ratio"] = r["campaign_seconds"] / (1000 * per_sample)
    ns = sorted(by_n)
    for a, b in zip(ns, ns[1:], strict=False):
        result[f"time_ratio_{b}_over_{a}"] = by_n[b]["campaign_seconds"] / by_n[a]["campaign_seconds"]
        result[f"rss_ratio_{b}_over_{a}"] = by_n[b]["peak_rss_mb"] / by_n[a]["peak_rss_mb"]
    return result


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
