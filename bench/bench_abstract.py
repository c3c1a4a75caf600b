"""Abstract model: 1000 payload samples of the 90° turn, compiled batched RK4 vs a per-sample
``scipy.integrate.solve_ivp`` loop over the same right-hand side, in the same run.

The solve_ivp loop is timed on a subset (``N_IVP`` samples) and scaled to ``N_SAMPLES`` (reported as
such). Memory: tracemalloc peak of the batched run (numpy allocations included) and the process RSS.
"""

from __future__ import annotations

import time
import tracemalloc

import numpy as np
import psutil
from scipy.integrate import solve_ivp

from bayesval.manoeuvres import NinetyDegreeTurn
from bayesval.metrics import compute_metrics
from bayesval.vehicles.params import AbstractParams
from bayesval.vehicles.single_track import make_rhs, simulate_abstract

N_SAMPLES = 1000
N_IVP = 20
DT = 0.01
PAYLOAD_MAX = 24000.0  # kg, payload fraction 1 (§5.2.1)


def main() -> dict:
    params = AbstractParams()
    man = NinetyDegreeTurn()
    rng = np.random.default_rng(0)
    m2 = params.m2 + PAYLOAD_MAX * rng.uniform(0.0, 1.0, N_SAMPLES)

    t0 = time.perf_counter()
    simulate_abstract(params, man, dt=DT, n_samples=2)
    first_call = time.perf_counter() - t0  # numba compile, or load from its on-disk cache

    rss0 = psutil.Process().memory_info().rss
    t0 = time.perf_counter()
    c0 = time.process_time()
    run = simulate_abstract(params, man, dt=DT, per_sample={"m2": m2})
    batched = time.perf_counter() - t0
    batched_cpu = time.process_time() - c0
    rss1 = psutil.Process().memory_info().rss
    del run
    tracemalloc.start()  # a second run for the memory peak (tracing slows allocations)
    run = simulate_abstract(params, man, dt=DT, per_sample={"m2": m2})
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()

    compute_metrics(run.isel(sample=slice(0, 2)), man)  # compile the metric kernels
    t0 = time.perf_counter()
    metrics = compute_metrics(run, man)
    metrics_s = time.perf_counter() - t0

    t_grid = man.time_grid(DT)
    t0 = time.perf_counter()
    ivp_peaks = []
    for i in range(N_IVP):
        f = make_rhs(params.with_overrides(m2=float(m2[i])), man)
        sol = solve_ivp(f, (0.0, man.duration), np.zeros(7), method="RK45", t_eval=t_grid,
                        rtol=1e-6, atol=1e-8)
        ivp_peaks.append(np.max(np.abs(sol.y[4])))
    ivp_subset = time.perf_counter() - t0
    ivp_scaled = ivp_subset * N_SAMPLES / N_IVP
    rk4_peaks = metrics["peak_yaw_rate_tractor"].values[:N_IVP]

    return {
        "samples": N_SAMPLES,
        "time_steps": int(t_grid.size),
        "dt_s": DT,
        "first_call_compile_or_cache_s": first_call,
        "batched_rk4_wall_s": batched,
        "batched_rk4_cpu_s": batched_cpu,
        "metrics_wall_s": metrics_s,
        "solve_ivp_subset_samples": N_IVP,
        "solve_ivp_subset_wall_s": ivp_subset,
        "solve_ivp_scaled_to_all_samples_s": ivp_scaled,
        "speedup_vs_solve_ivp": ivp_scaled / batched,
        "peak_yaw_rate_max_rel_diff_rk4_vs_solve_ivp": float(np.max(np.abs(rk4_peaks / ivp_peaks - 1))),
        "tracemalloc_peak_mb": peak / 2**20,
        "rss_increase_mb": (rss1 - rss0) / 2**20,
        "load_average_1min": psutil.getloadavg()[0],
        "rss_mb": rss1 / 2**20,
        "failed_samples": int(run["failed"].sum()),
    }


if __name__ == "__main__":
    import json

    print(json.dumps(main(), indent=2))
