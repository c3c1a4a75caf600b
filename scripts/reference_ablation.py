"""Where TC1's off-tracking difference comes from, and the largest tyre slips of the 90° turn.

Two measurements on the default study's manoeuvre (the thesis's 90° turn, 30 km/h) and test case TC1
(the calibrated abstract model, driven by the reference's speed, axle loads and added masses as in a
campaign):

1. **Features switched off one at a time.** d = |x_A − x_I| / |x_I| of the peak low-speed off-tracking
   (and of the peak tractor yaw rate, for comparison) with the full reference, then with one of its
   features removed; a feature's share of d is d(full) − d(without it), in percentage points:

   - tyre saturation: ``mu_road = 1000`` (B α → 0: the Magic Formula becomes Ky(Fz) α, linear in
     slip, and the linearised roll-centre force is no longer clipped; the load dependence of Ky stays);
   - load-degressive cornering stiffness: the tyre's ``PKY2 = 1000`` (Ky ∝ Fz, with LKY recalibrated
     to Table 5.1, so the axle cornering coefficients keep their zero-payload values at every load and
     lateral load transfer no longer lowers an axle's stiffness; the saturation stays);
   - tyre relaxation: ``relaxation_length = 0``;
   - roll: ``rigid_roll = True`` (the roll DOFs locked; the roll-centre share of the load transfer stays);
   - the exact two-track slip: ``small_angle_slip = True``;
   - longitudinal forces: ``rolling_resistance = 0``, ``drag_area = 0``;
   - and ``linear_tyres = True`` (Fy = Ky(static load) α: saturation and dynamic load sensitivity off
     together) for comparison.

2. **Largest lagged slip tan α' per axle** (both wheels, the whole run) at payloads 0, 0.5 and 1,
   integrated independently of the model's RK4 by ``solve_ivp`` (DOP853, rtol 1e-9) on
   ``ReferenceModel.rhs_callable``; with it the slope of the Magic-Formula curve there, (∂Fy/∂α)/Ky,
   and the ratio of the linearised force Ky α to the Magic-Formula force at the static tyre load
   (the roll-centre load transfer uses the linearised force).

Usage: ``python scripts/reference_ablation.py [--json OUT.json]``; prints Markdown tables.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

import numpy as np
from scipy.integrate import solve_ivp

from bayesval.campaign import load_study
from bayesval.metrics import compute_metrics
from bayesval.vehicles.inputs import DriveInputs
from bayesval.vehicles.outputs import AXLES
from bayesval.vehicles.reference import ISLIP, ReferenceModel
from bayesval.vehicles.reference_params import ReferenceParams
from bayesval.vehicles.single_track import simulate_abstract
from bayesval.vehicles.tyres import MagicFormulaLateral, cornering_stiffness, lateral_force, slope_ratio

PAYLOADS = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
SLIP_PAYLOADS = (0.0, 0.5, 1.0)
METRICS = ("peak_low_speed_offtracking", "peak_yaw_rate_tractor")
VARIANTS: dict[str, dict] = {
    "full reference": {},
    "without tyre saturation (mu_road = 1000)": {"mu_road": 1000.0},
    "without load-degressive stiffness (PKY2 = 1000)": {"tyre": MagicFormulaLateral(PKY2=1000.0)},
    "without relaxation (relaxation_length = 0)": {"relaxation_length": 0.0},
    "without roll (rigid_roll)": {"rigid_roll": True},
    "with small-angle slip (small_angle_slip)": {"small_angle_slip": True},
    "without longitudinal forces (rolling_resistance = drag_area = 0)": {"rolling_resistance": 0.0,
                                                                         "drag_area": 0.0},
    "linear tyres (linear_tyres)": {"linear_tyres": True},
}


def differences(study, params: ReferenceParams) -> dict[str, np.ndarray]:
    """d [%] per metric at PAYLOADS for TC1, the abstract model driven by this reference's run."""
    man, dt = study.manoeuvre, study.spec.dt
    run = ReferenceModel(params).simulate({"payload_fraction": PAYLOADS}, man, dt)
    if run["failed"].any() or run["validity"].any():
        raise SystemExit(f"a reference run failed or left the validity envelope: "
                         f"{list(run['failure_reason'].values)} {list(run['validity_reason'].values)}")
    tc1 = study.test_case_params()["TC1"]
    abstract = simulate_abstract(tc1, man, dt=dt, inputs=DriveInputs.from_run(run))
    x_i = compute_metrics(run, man, keys=METRICS)
    x_a = compute_metrics(abstract, man, keys=METRICS)
    return {k: 100 * np.abs(x_a[k].values - x_i[k].values) / np.abs(x_i[k].values) for k in METRICS}


def largest_slips(study, payload: float) -> dict[str, dict[str, float]]:
    """Per axle: the largest |tan α'| of its two wheel positions over the run, its time [s], the
    curve's slope there over Ky and Ky α / Fy_MF at the static tyre load."""
    model = ReferenceModel()
    p = model.params
    man = study.manoeuvre
    f, x0 = model.rhs_callable({"payload_fraction": payload}, man)
    t = man.time_grid(study.spec.dt)
    sol = solve_ivp(f, (0.0, float(t[-1])), x0, method="DOP853", t_eval=t, rtol=1e-9, atol=1e-12)
    fz = p.static_axle_loads(payload)
    lky = p.ky_scales()
    lmu = p.mu_road / p.tyre.PDY1
    out = {}
    for j, axle in enumerate(AXLES):
        slip = np.abs(sol.y[ISLIP + 2 * j: ISLIP + 2 * j + 2])
        side, k = np.unravel_index(np.argmax(slip), slip.shape)
        a = float(slip[side, k])
        fz_tyre = fz[j] / (2 * p.TYRES_PER_SIDE[j])
        ky = float(cornering_stiffness(fz_tyre, p.tyre, lky=lky[j]))
        fy = float(lateral_force(a, fz_tyre, p.tyre, lky=lky[j], lmu=lmu))
        out[axle] = {"slip": a, "time_s": float(t[k]),
                     "slope_over_ky": float(slope_ratio(a, fz_tyre, p.tyre, lky=lky[j], lmu=lmu)),
                     "linearised_over_mf": ky * a / fy}
    return out


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="also write the numbers to this JSON file")
    args = parser.parse_args(argv)
    study = load_study()
    base = ReferenceParams()
    d = {name: differences(study, dataclasses.replace(base, **change))
         for name, change in VARIANTS.items()}
    full = d["full reference"]
    head = " | ".join(f"p = {p:g}" for p in PAYLOADS)
    for metric in METRICS:
        print(f"\n### TC1, {metric}: d [%] and the feature's share d(full) − d(variant) [points]\n")
        print(f"| reference | {head} |")
        print("|" + " --- |" * (len(PAYLOADS) + 1))
        for name, values in d.items():
            cells = [f"{v:.2f}" if name == "full reference" else f"{v:.2f} ({s:+.2f})"
                     for v, s in zip(values[metric], full[metric] - values[metric], strict=True)]
            print(f"| {name} | " + " | ".join(cells) + " |")
    slips = {p: largest_slips(study, p) for p in SLIP_PAYLOADS}
    print("\n### Largest lagged slip |tan α'| per axle on the 90° turn (both wheels, whole run)\n")
    cols = [f"p = {p:g}: slip (t [s], slope/Ky, Ky α / Fy)" for p in SLIP_PAYLOADS]
    print("| axle | " + " | ".join(cols) + " |")
    print("|" + " --- |" * (len(SLIP_PAYLOADS) + 1))
    for axle in AXLES:
        cells = [f"{s['slip']:.4f} ({s['time_s']:.2f}, {s['slope_over_ky']:.2f}, "
                 f"{s['linearised_over_mf']:.3f})" for s in (slips[p][axle] for p in SLIP_PAYLOADS)]
        print(f"| {axle} | " + " | ".join(cells) + " |")
    result = {"payload_fraction": PAYLOADS.tolist(),
              "d_percent": {n: {k: v.tolist() for k, v in m.items()} for n, m in d.items()},
              "largest_slip": {str(p): s for p, s in slips.items()}}
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(result, fh, indent=1)
    return result


if __name__ == "__main__":
    main(sys.argv[1:])
