"""Sensitivity analysis and validity domain against a plain Monte Carlo campaign of the same number of
runs, in the same process and run (ratios; the machine may be loaded).

- Sobol' (SALib, Saltelli scheme, N = 512 base samples) of the default study with four uncertain
  parameters (payload fraction, payload CoG height, road friction, cornering-stiffness scale):
  N · (k + 2) = 3072 runs of the reference and three test cases; target ≤ 60 s;
- the validity domain of the default study (one uncertain parameter; all three test cases, which share
  the reference runs): grid and bisection batches; target ≤ 20 s for one test case;
- the metamodel validity domain of one test case (TC1) of the default study with payload fraction and
  road friction uncertain: Gaussian-process fits, adaptive rounds and the held-out runs; target ≤ 20 s.
"""

from __future__ import annotations

import time
from importlib import resources

import numpy as np

from bayesval.campaign import loads_study, packaged_study
from bayesval.campaign.runner import sample_values, simulate_batch
from bayesval.study.sensitivity import study_sensitivity
from bayesval.study.validity_domain import study_validity_domain

MU_ROAD = """
[uncertain.mu_road]
distribution = "uniform"
loc = 0.3
scale = 0.7
"""

EXTRA = """
[uncertain.payload_cog_height]
distribution = "uniform"
loc = 1.5
scale = 1.1

[uncertain.mu_road]
distribution = "uniform"
loc = 0.3
scale = 0.7

[uncertain.cornering_stiffness_scale]
distribution = "uniform"
loc = 0.85
scale = 0.3
"""


def four_parameter_study():
    text = resources.files("bayesval").joinpath("studies", "thesis_90deg_turn.toml").read_text()
    return loads_study(text + EXTRA, source="default study + 3 uncertain parameters")


def two_parameter_one_test_case_study():
    """The default study's TC1 with payload fraction and road friction uncertain."""
    from bayesval.campaign.config import Study

    text = resources.files("bayesval").joinpath("studies", "thesis_90deg_turn.toml").read_text()
    study = loads_study(text + MU_ROAD, source="default study + mu_road")
    return Study(study.spec.model_copy(update={"test_cases": study.spec.test_cases[:1]}), study.source)


def plain_campaign(study, n: int) -> float:
    """Seconds of n Monte Carlo runs through the campaign's simulate_batch in chunks of chunk_size."""
    t = time.perf_counter()
    size = study.spec.chunk_size
    for a in range(0, n, size):
        labels = np.arange(a, min(a + size, n))
        simulate_batch(study, sample_values(study, labels), labels)
    return time.perf_counter() - t


def main() -> dict:
    study = four_parameter_study()
    plain_campaign(study, 8)                       # compile and warm up
    t = time.perf_counter()
    res = study_sensitivity(study, "sobol", 512)
    sobol = time.perf_counter() - t
    mc = plain_campaign(study, res["runs"])
    one = packaged_study("thesis_90deg_turn.toml")
    t = time.perf_counter()
    domain = study_validity_domain(one)
    vd = time.perf_counter() - t
    vd_runs = next(iter(domain["TC1"].values()))["runs"]
    mc_vd = plain_campaign(one, vd_runs)
    two = two_parameter_one_test_case_study()
    t = time.perf_counter()
    gp_domain = study_validity_domain(two)["TC1"]
    gp = time.perf_counter() - t
    gp_runs = next(iter(gp_domain.values()))["runs"]
    mc_gp = plain_campaign(two, gp_runs)
    st = {p: round(v["ST"], 3) for p, v in res["indices"]["TC1"]["peak_low_speed_offtracking"].items()}
    return {
        "sobol_runs": res["runs"],
        "sobol_seconds": sobol,
        "sobol_over_plain_mc_same_runs": sobol / mc,
        "plain_mc_seconds": mc,
        "sobol_target_60s_met": sobol <= 60.0,
        "TC1_offtracking_ST": st,
        "validity_domain_seconds_all_test_cases": vd,
        "validity_domain_runs": vd_runs,
        "validity_domain_over_plain_mc_same_runs": vd / mc_vd,
        "validity_domain_target_20s_met": vd <= 20.0,
        "TC1_intervals": {m: v["intervals"]["payload_fraction"] for m, v in domain["TC1"].items()},
        "metamodel_domain_seconds_one_test_case": gp,
        "metamodel_domain_runs": gp_runs,
        "metamodel_domain_over_plain_mc_same_runs": gp / mc_gp,
        "metamodel_domain_target_20s_met": gp <= 20.0,
        "TC1_two_parameter_shares": {m: [round(v["valid_share"], 3), round(v["p_valid_share"], 3)]
                                     for m, v in gp_domain.items()},
        "TC1_two_parameter_holdout_below_eps": {m: v["holdout"]["error_below_epsilon"]
                                                for m, v in gp_domain.items()},
    }
