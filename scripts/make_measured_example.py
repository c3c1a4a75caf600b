"""Generate the synthetic "measured" runs of ``examples/measured/``: the built-in reference driven
through the thesis study's 90° turn as a test track would see it (§6.3, non-parallel data).

- **unknown payload**: each run's payload fraction is drawn from U(0, 1); the table gives it, rounded
  to 0.1 as a loading note would, for every other run only (the others are left empty);
- **driver noise**: each run's steering amplitude and speed are the manoeuvre's times 1 + N(0, 0.02)
  and 1 + N(0, 0.01), and its steering starts N(0, 0.1) s earlier or later;
- **sensor noise**: each metric value is multiplied by 1 + N(0, 0.005).

The runs are simulated one by one (each its own manoeuvre), their eight metrics computed on their own
manoeuvre, and written one row a run.

    python scripts/make_measured_example.py [OUT_CSV] [--runs N] [--seed S]   # default 12 runs
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
from pathlib import Path

import numpy as np

from bayesval.campaign import load_study
from bayesval.metrics import compute_metrics
from bayesval.vehicles.reference import ReferenceModel

ROOT = Path(__file__).resolve().parents[1]
#: relative sd of the steering amplitude and of the speed between runs (driver noise)
STEER_SD, SPEED_SD = 0.02, 0.01
#: sd of the start of the steering [s] (driver noise)
START_SD = 0.1
#: relative sd of a measured metric value (sensor noise)
SENSOR_SD = 0.005


def measured_runs(n_runs: int = 12, seed: int = 2021063) -> tuple[list[str], list[list[str]]]:
    """The header and the rows of ``n_runs`` synthetic measured runs (module docstring)."""
    study = load_study(None)
    keys = list(study.metric_keys)
    rng = np.random.default_rng(seed)
    model = ReferenceModel()
    rows = []
    for k in range(n_runs):
        payload = float(rng.uniform(0.0, 1.0))
        base = study.manoeuvre
        shift = float(rng.normal(0.0, START_SD))
        man = dataclasses.replace(base, amplitude=base.amplitude * (1 + rng.normal(0.0, STEER_SD)),
                                  speed=base.speed * (1 + rng.normal(0.0, SPEED_SD)),
                                  t0=base.t0 + shift, t1=base.t1 + shift, t2=base.t2 + shift,
                                  t3=base.t3 + shift)
        run = model.simulate({"payload_fraction": np.array([payload])}, man, study.spec.dt)
        m = compute_metrics(run, man, keys=keys)
        values = [float(m[key].values[0]) * (1 + rng.normal(0.0, SENSOR_SD)) for key in keys]
        known = f"{round(payload, 1):.1f}" if k % 2 == 0 else ""
        rows.append([f"run{k + 1:02d}", known, *(f"{v:.6g}" for v in values)])
    return ["run", "payload_fraction", *keys], rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", type=Path, default=ROOT / "examples" / "measured" / "runs.csv")
    parser.add_argument("--runs", type=int, default=12)
    parser.add_argument("--seed", type=int, default=2021063)
    args = parser.parse_args()
    header, rows = measured_runs(args.runs, args.seed)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with args.out.open("w", newline="") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(header)
        writer.writerows(rows)
    print(f"{args.runs} measured runs written to {args.out}")


if __name__ == "__main__":
    main()
