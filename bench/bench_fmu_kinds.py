"""FMU kinds against the built-in models, per sample, in one process on one thread (ratios to the
built-in model measured in the same run): the reference as FMI 2.0 and 3.0 co-simulation FMUs and
as an FMI 3.0 model-exchange FMU, and the abstract (single-track) model as an FMI 2.0 co-simulation
FMU driven by the built-in reference's runs.

Target: an FMU ≤ 3× its built-in model per sample. The co-simulation FMUs step the built-in RK4 one
communication step per ``doStep`` through FMPy's and pythonfmu's C/Python layers (three FMI calls
and a Python slave per step); the model-exchange FMU has bayesval's RK4 call it four times per step.
"""

from __future__ import annotations

import importlib.resources
import os
import sys
import tempfile
import time
from pathlib import Path

N_SAMPLES = int(os.environ.get("BAYESVAL_BENCH_FMU_KINDS_SAMPLES", "50"))


def _timed(simulate, few, every) -> tuple[float, object]:
    """Seconds per sample of ``simulate(*every)`` after a warm-up run ``simulate(*few)``, and its run."""
    simulate(*few)
    t0 = time.perf_counter()
    run = simulate(*every)
    return (time.perf_counter() - t0) / N_SAMPLES, run


def main() -> dict:
    import numba
    import numpy as np

    from bayesval.campaign import loads_study
    from bayesval.campaign.abstract import make_abstract_models
    from bayesval.campaign.plugins import make_reference
    from bayesval.campaign.sampling import draw_samples
    from bayesval.vehicles.inputs import DriveInputs
    from bayesval.vehicles.reference_fmu import export_reference_fmu
    from bayesval.vehicles.single_track_fmu import export_single_track_fmu

    text = importlib.resources.files("bayesval").joinpath("studies", "thesis_90deg_turn.toml").read_text()
    out: dict = {"samples": N_SAMPLES, "target_fmu_over_builtin": 3.0}
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            base = Path(tmp)
            export_reference_fmu(base / "cs2.fmu")
            export_reference_fmu(base / "cs3.fmu", 3)
            export_reference_fmu(base / "me3.fmu", 3, model_exchange=True)
            export_single_track_fmu(base / "single_track.fmu")
            builtin = loads_study(text, "builtin.toml", base)
            samples = draw_samples(builtin.spec.uncertain, np.arange(N_SAMPLES), builtin.spec.seed)
            few = {k: v[:2] for k, v in samples.items()}
            runs = {}
            for name in ("builtin", "cs2", "cs3", "me3"):
                study = builtin if name == "builtin" else loads_study(
                    text.replace('[reference]\nmodel = "builtin"\n\n[reference.params]\n',
                                 f'[reference]\nmodel = "fmu"\npath = "{name}.fmu"\n'), f"{name}.toml", base)
                man, dt = study.manoeuvre, study.spec.dt
                out[f"reference_{name}_s_per_sample"], runs[name] = _timed(
                    make_reference(study).simulate, (few, man, dt), (samples, man, dt))
                out[f"reference_{name}_over_builtin"] = (out[f"reference_{name}_s_per_sample"]
                                                        / out["reference_builtin_s_per_sample"])
            inputs = DriveInputs.from_run(runs["builtin"])
            two = DriveInputs(t=inputs.t, vx=inputs.vx[:2], fz=inputs.fz[:2], m_add=inputs.m_add[:2])
            fmu_abstract = loads_study(text + '\n[abstract]\nmodel = "fmu"\npath = "single_track.fmu"\n',
                                       "abstract.toml", base)
            for name, study in (("builtin", builtin), ("cs2", fmu_abstract)):
                man, dt = study.manoeuvre, study.spec.dt
                out[f"abstract_{name}_s_per_sample"], _ = _timed(
                    make_abstract_models(study)["TC1"].simulate, ({}, man, dt, two), ({}, man, dt, inputs))
            out["abstract_cs2_over_builtin"] = (out["abstract_cs2_s_per_sample"]
                                               / out["abstract_builtin_s_per_sample"])
    finally:
        numba.set_num_threads(threads)
    return out


if __name__ == "__main__":
    print(main(), file=sys.stdout)
