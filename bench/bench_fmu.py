"""FMU reference campaign: 200 samples × 3 test cases of the default study with the exported reference
FMU (``[reference] model = "fmu"``) against the built-in reference on the same samples, in the same
run, on 1 and 2 local Dask worker processes (wall seconds per sample and their ratio).

Target: FMU overhead ≤ 3× the built-in reference per sample on one core. The FMU steps the built-in
model's RK4 one communication step at a time through FMPy's and pythonfmu's C/Python layers, so its
cost per sample is dominated by the per-step calls, not by the physics.
"""

from __future__ import annotations

import importlib.resources
import os
import sys
import tempfile
import time
from pathlib import Path

from bayesval.campaign import loads_study, run_campaign
from bayesval.vehicles.reference_fmu import export_reference_fmu

N_SAMPLES = int(os.environ.get("BAYESVAL_BENCH_FMU_SAMPLES", "200"))


def _timed(study, folder: Path, workers: int) -> float:
    t0 = time.perf_counter()
    run_campaign(study, folder, workers=workers, progress=False)
    return time.perf_counter() - t0


def _reference_only(studies: dict) -> dict:
    """The reference runs alone, in this process on one thread: seconds per sample and the ratio."""
    import numba
    import numpy as np

    from bayesval.campaign.plugins import make_reference
    from bayesval.campaign.sampling import draw_samples

    study = studies["builtin"]
    samples = draw_samples(study.spec.uncertain, np.arange(N_SAMPLES), study.spec.seed)
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        res = {}
        for name, s in studies.items():
            ref = make_reference(s)
            ref.simulate({k: v[:2] for k, v in samples.items()}, s.manoeuvre, s.spec.dt)   # warm
            t0 = time.perf_counter()
            ref.simulate(samples, s.manoeuvre, s.spec.dt)
            res[f"{name}_reference_only_1core_s_per_sample"] = (time.perf_counter() - t0) / N_SAMPLES
    finally:
        numba.set_num_threads(threads)
    res["fmu_over_builtin_reference_only_1core"] = (res["fmu_reference_only_1core_s_per_sample"]
                                                    / res["builtin_reference_only_1core_s_per_sample"])
    return res


def main() -> dict:
    text = importlib.resources.files("bayesval").joinpath("studies", "thesis_90deg_turn.toml").read_text()
    fmu_text = text.replace('[reference]\nmodel = "builtin"\n\n[reference.params]\n',
                            '[reference]\nmodel = "fmu"\npath = "truck_reference.fmu"\n')
    out: dict = {"samples": N_SAMPLES, "test_cases": 3}
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp)
        export_reference_fmu(base / "truck_reference.fmu")
        studies = {"builtin": loads_study(text, "builtin.toml", base).with_samples(N_SAMPLES),
                   "fmu": loads_study(fmu_text, "fmu.toml", base).with_samples(N_SAMPLES)}
        for name, study in studies.items():   # warm the numba caches
            run_campaign(study.with_samples(2), base / f"warm_{name}", workers=0, progress=False)
        out.update(_reference_only(studies))
        for workers in (1, 2):
            for name, study in studies.items():
                wall = _timed(study, base / f"{name}_{workers}", workers)
                out[f"{name}_{workers}w_s_per_sample"] = wall / N_SAMPLES
            out[f"fmu_over_builtin_{workers}w"] = (out[f"fmu_{workers}w_s_per_sample"]
                                                  / out[f"builtin_{workers}w_s_per_sample"])
        out["fmu_speedup_2w_over_1w"] = out["fmu_1w_s_per_sample"] / out["fmu_2w_s_per_sample"]
        out["target_fmu_over_builtin_1w"] = 3.0
    return out


if __name__ == "__main__":
    print(main(), file=sys.stdout)
