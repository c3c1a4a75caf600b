"""Reference model: 1000 payload samples of the 90° turn, compiled batched RK4 (numba, ``prange``
over samples) vs a per-sample ``scipy.integrate.solve_ivp`` loop over the same compiled right-hand
side (``ReferenceModel.rhs_callable``), in the same run.

The solve_ivp loop is timed on a subset (``N_IVP`` samples) and scaled to ``N_SAMPLES`` (reported as
such). Memory: tracemalloc peak of a batched run (numpy allocations included) and the process RSS.
Target: the batched reference well under 3.5 s wall for 1000 samples on 2 cores, and the reference
plus the abstract model it drives (one test case) under 5 s. On a shared
machine the wall time depends on the others' load, so CPU seconds are reported beside it
(``batched_rk4_wall_on_idle_cores_s`` = CPU seconds / threads) and the speed-up both ways.
"""

from __future__ import annotations

import time
import tracemalloc

import numba
import numpy as np
import psutil
from scipy.integrate import solve_ivp

from bayesval.manoeuvres import NinetyDegreeTurn
from bayesval.metrics import compute_metrics
from bayesval.vehicles.inputs import DriveInputs
from bayesval.vehicles.params import AbstractParams
from bayesval.vehicles.reference import IR1, ReferenceModel
from bayesval.vehicles.single_track import simulate_abstract

N_SAMPLES = 1000
N_IVP = 10
DT = 0.01


def main() -> dict:
    model = ReferenceModel()
    man = NinetyDegreeTurn()
    payload = np.random.default_rng(0).uniform(0.0, 1.0, N_SAMPLES)

    t0 = time.perf_counter()
    model.simulate({"payload_fraction": payload[:2]}, man, dt=DT)
    first_call = time.perf_counter() - t0  # numba compile, or load from its on-disk cache

    load = psutil.getloadavg()[0]
    rss0 = psutil.Process().memory_info().rss
    t0 = time.perf_counter()
    c0 = time.process_time()
    run = model.simulate({"payload_fraction": payload}, man, dt=DT)
    batched = time.perf_counter() - t0
    batched_cpu = time.process_time() - c0
    rss1 = psutil.Process().memory_info().rss

    # the abstract model driven by this reference run (speed, axle loads, added masses), as in a
    # campaign's test case: the pair is what the "reference + abstract" target is about
    inputs = DriveInputs.from_run(run)
    simulate_abstract(AbstractParams(), man, dt=DT, inputs=DriveInputs(
        t=inputs.t, vx=inputs.vx[:2], fz=inputs.fz[:2], m_add=inputs.m_add[:2]))  # compile / cache
    t0 = time.perf_counter()
    c0 = time.process_time()
    simulate_abstract(AbstractParams(), man, dt=DT, inputs=inputs)
    abstract = time.perf_counter() - t0
    abstract_cpu = time.process_time() - c0
    del run
    tracemalloc.start()  # a second run for the memory peak (tracing slows allocations)
    run = model.simulate({"payload_fraction": payload}, man, dt=DT)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()

    compute_metrics(run.isel(sample=slice(0, 2)), man)  # compile the metric kernels
    t0 = time.perf_counter()
    metrics = compute_metrics(run, man)
    metrics_s = time.perf_counter() - t0

    t_grid = man.time_grid(DT)
    t0 = time.perf_counter()
    c0 = time.process_time()
    ivp_peaks = []
    ivp_max_diff = 0.0
    for i in range(N_IVP):
        f, x0 = model.rhs_callable({"payload_fraction": float(payload[i])}, man)
        sol = solve_ivp(f, (0.0, man.duration), x0, method="RK45", t_eval=t_grid, rtol=1e-6, atol=1e-8)
        ivp_peaks.append(np.max(np.abs(sol.y[IR1])))
        ivp_max_diff = max(ivp_max_diff, float(np.max(np.abs(sol.y[IR1] - run["yaw_rate1"].values[i]))))
    ivp_subset = time.perf_counter() - t0
    ivp_subset_cpu = time.process_time() - c0
    ivp_scaled = ivp_subset * N_SAMPLES / N_IVP
    rk4_peaks = metrics["peak_yaw_rate_tractor"].values[:N_IVP]

    return {
        "samples": N_SAMPLES,
        "time_steps": int(t_grid.size),
        "dt_s": DT,
        "states_per_sample": int(run.attrs.get("n_states", 22)),
        "numba_threads": numba.get_num_threads(),
        "first_call_compile_or_cache_s": first_call,
        "batched_rk4_wall_s": batched,
        "batched_rk4_cpu_s": batched_cpu,
        # the machine may be shared: CPU seconds over the cores is the wall time on idle cores
        "batched_rk4_wall_on_idle_cores_s": batched_cpu / numba.get_num_threads(),
        "target_wall_s": 3.5,
        "abstract_driven_wall_s": abstract,
        "abstract_driven_cpu_s": abstract_cpu,
        "reference_plus_abstract_wall_s": batched + abstract,
        "reference_plus_abstract_cpu_s": batched_cpu + abstract_cpu,
        "reference_plus_abstract_wall_on_idle_cores_s":
            (batched_cpu + abstract_cpu) / numba.get_num_threads(),
        "reference_plus_abstract_target_wall_s": 5.0,
        "metrics_wall_s": metrics_s,
        "solve_ivp_subset_samples": N_IVP,
        "solve_ivp_subset_wall_s": ivp_subset,
        "solve_ivp_scaled_to_all_samples_s": ivp_scaled,
        "speedup_vs_solve_ivp": ivp_scaled / batched,
        "solve_ivp_scaled_cpu_s": ivp_subset_cpu * N_SAMPLES / N_IVP,
        "speedup_vs_solve_ivp_cpu": ivp_subset_cpu * N_SAMPLES / N_IVP / batched_cpu,
        "peak_yaw_rate_max_rel_diff_rk4_vs_solve_ivp": float(np.max(np.abs(rk4_peaks / ivp_peaks - 1))),
        "yaw_rate_max_abs_diff_rk4_vs_solve_ivp_rad_s": ivp_max_diff,
        "tracemalloc_peak_mb": peak / 2**20,
        "rss_increase_mb": (rss1 - rss0) / 2**20,
        "rss_mb": rss1 / 2**20,
        "load_average_1min_before_batch": load,
        "failed_samples": int(run["failed"].sum()),
    }


if __name__ == "__main__":
    import json

    print(json.dumps(main(), indent=2))
