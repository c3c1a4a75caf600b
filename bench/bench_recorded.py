"""Recorded runs: loading 1000 runs of the 90° turn (MDF4 and CSV, TruckSim-style names and non-SI
units, 1701 time steps each) through the study's channel map onto its grid, against the built-in
reference simulating the same 1000 samples, in the same run; and the campaign of 200 samples on
recorded runs against the built-in reference's campaign on the same samples.

Target: recorded runs load at >= 200 runs/s (each format). Ratios are what to read on a loaded
machine; the absolute rates move with the others' load.
"""

from __future__ import annotations

import importlib.resources
import tempfile
import time
from pathlib import Path

import numpy as np

from bayesval.campaign import loads_study, run_campaign
from bayesval.campaign.plugins import make_reference
from bayesval.campaign.recorded_export import channels_toml, export_runs
from bayesval.campaign.sampling import draw_samples
from bayesval.vehicles.reference import ReferenceModel

N_RUNS = 1000
N_CAMPAIGN = 200
BASE = importlib.resources.files("bayesval").joinpath("studies", "thesis_90deg_turn.toml").read_text()
BUILTIN_REF = '[reference]\nmodel = "builtin"\n\n[reference.params]\n'


def _recorded_text(index: str, samples: int) -> str:
    ref = f'[reference]\nmodel = "recorded"\nindex = "{index}"\n' + channels_toml()
    return BASE.replace(BUILTIN_REF, ref).replace("samples = 1000", f"samples = {samples}")


def main() -> dict:
    builtin = loads_study(BASE)
    values = draw_samples(builtin.spec.uncertain, np.arange(N_RUNS), builtin.spec.seed)
    model = ReferenceModel()
    model.simulate({k: v[:2] for k, v in values.items()}, builtin.manoeuvre, builtin.spec.dt)  # compile
    t0 = time.perf_counter()
    run = model.simulate(values, builtin.manoeuvre, builtin.spec.dt)
    simulate_s = time.perf_counter() - t0
    out: dict = {"runs": N_RUNS, "builtin_reference_runs_per_s": N_RUNS / simulate_s}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for fmt in ("mf4", "csv"):
            t0 = time.perf_counter()
            export_runs(run, values, root / fmt, formats=(fmt,))
            out[f"{fmt}_export_s"] = time.perf_counter() - t0
            study = loads_study(_recorded_text(f"{fmt}/index.csv", N_RUNS), base_dir=root)
            ref = make_reference(study)
            ref.load(np.arange(2), study.manoeuvre, study.spec.dt)  # imports, pint registry
            t0 = time.perf_counter()
            loaded = ref.load(np.arange(N_RUNS), study.manoeuvre, study.spec.dt)
            load_s = time.perf_counter() - t0
            assert np.allclose(loaded["yaw_rate1"].values, run["yaw_rate1"].values, rtol=1e-12, atol=1e-15)
            out[f"{fmt}_load_runs_per_s"] = N_RUNS / load_s
            out[f"{fmt}_load_vs_builtin_simulate"] = simulate_s / load_s
            out[f"{fmt}_meets_200_runs_per_s"] = N_RUNS / load_s >= 200
        # campaigns on the same samples: recorded (MDF4 files) vs built-in
        few = BASE.replace("samples = 1000", f"samples = {N_CAMPAIGN}")
        t0 = time.perf_counter()
        a = run_campaign(loads_study(few), root / "c_builtin", progress=False)
        builtin_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        b = run_campaign(loads_study(_recorded_text("mf4/index.csv", N_CAMPAIGN), base_dir=root),
                         root / "c_recorded", progress=False)
        recorded_s = time.perf_counter() - t0
        out["campaign_samples"] = N_CAMPAIGN
        out["campaign_builtin_s"] = builtin_s
        out["campaign_recorded_s"] = recorded_s
        out["campaign_recorded_vs_builtin_time"] = recorded_s / builtin_s
        ok = np.isfinite(a["d"].values)
        out["campaign_max_rel_d_difference"] = float(
            np.max(np.abs(b["d"].values[ok] - a["d"].values[ok]) / np.abs(a["d"].values[ok])))
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(main(), indent=2, default=float))
