"""Generate the recorded runs of ``examples/recorded/``: the built-in reference's runs of the thesis
study's first samples (same seed), exported as a 50 Hz logger would in the style of TruckSim
(``AVz`` in deg/s, ``Ay`` in g, ``Vx`` in km/h, ``Fz_A1`` in kN, …), in MDF4 and CSV in turn, with
their index table.

    python scripts/make_recorded_example.py [OUT_DIR] [--runs N]     # default examples/recorded/runs, 12
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from bayesval.campaign import load_study
from bayesval.campaign.recorded_export import export_runs
from bayesval.campaign.sampling import draw_samples
from bayesval.vehicles.reference import ReferenceModel

ROOT = Path(__file__).resolve().parents[1]
#: the logger's step [s] (50 Hz): the study's dt is 0.01 s, so the runs are resampled onto its grid
LOGGER_STEP = 0.02


def make_runs(out_dir: Path, n_runs: int = 12) -> Path:
    """Write ``n_runs`` runs and ``index.csv`` to ``out_dir``; return the index path."""
    study = load_study(None)
    values = draw_samples(study.spec.uncertain, np.arange(n_runs), study.spec.seed)
    run = ReferenceModel().simulate(values, study.manoeuvre, study.spec.dt)
    return export_runs(run, values, out_dir, formats=("mf4", "csv"), step=LOGGER_STEP)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", type=Path, default=ROOT / "examples" / "recorded" / "runs")
    parser.add_argument("--runs", type=int, default=12)
    args = parser.parse_args()
    index = make_runs(args.out, args.runs)
    print(f"{args.runs} runs and their index written to {index}")


if __name__ == "__main__":
    main()
