"""Calibration of the default study (`bayesval calibrate`): wall time of the Bayesian calibration against a
plain least-squares fit of the same parameters on the same reference runs, in the same run (ratio).

Two parameter sets: the default (five Ccy and five k, whose tridem split the manoeuvres do not identify,
so the sampler is expected not to converge) and the tridem tied to one coefficient and one k
(``Ccy21=Ccy22=Ccy23``, ``k21=k22=k23``). The compiled kernels are warmed up first.
"""

from __future__ import annotations

import time

import psutil

from bayesval.calibration import calibrate, least_squares_calibration
from bayesval.campaign import load_study

SETS = {
    "default_10": None,
    "tied_tridem_6": ["Ccy11", "Ccy12", "Ccy21=Ccy22=Ccy23", "k11", "k12", "k21=k22=k23"],
}


def main() -> dict:
    study = load_study(None)
    calibrate(study, params=["Ccy11"], draws=320, seed=1)  # compile / load the kernels
    out: dict = {"load_average_1min": psutil.getloadavg()[0]}
    for name, params in SETS.items():
        t0 = time.perf_counter()
        ls = least_squares_calibration(study, params=params)
        t_ls = time.perf_counter() - t0
        t0 = time.perf_counter()
        result = calibrate(study, params=params)
        t_cal = time.perf_counter() - t0
        out[name] = {
            "calibration_wall_s": t_cal,
            "least_squares_wall_s": t_ls,
            "ratio_calibration_to_least_squares": t_cal / t_ls,
            "timings": result.timings,
            "converged": result.converged,
            "rhat_max": result.to_dict()["diagnostics"]["rhat_max"],
            "not_identifiable": result.not_identifiable,
            "parameter_sets_evaluated": result.to_dict()["diagnostics"]["parameter_sets_evaluated"],
            "least_squares_parameter_sets": ls.evaluations,
            "posterior_means": {k: round(v, 5) for k, v in result.values().items()},
            "least_squares": {p.label: round(float(v), 5) for p, v in zip(result.design.parameters, ls.theta,
                                                                          strict=True)},
        }
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(main(), indent=2, default=float))
