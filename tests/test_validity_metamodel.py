"""Validity domain with several uncertain parameters (Gaussian-process metamodel): the valid share of
analytic d(x) with known valid regions, the held-out check, the adaptive runs near the boundary, and a
two-parameter study through ``bayesval run --validity-domain`` into results.json and the report."""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
import scipy.stats

from bayesval.errors import ParameterError
from bayesval.report.sensitivity import share_sentence, validity_maps
from bayesval.study.validity_metamodel import gp_validity_domain

#: payload-like U(0, 1) and a friction-like U(2, 4): the map through the ppf must not matter
DISTS = {"a": scipy.stats.uniform(0.0, 1.0), "b": scipy.stats.uniform(2.0, 2.0)}
RADIUS = 0.3


def analytic(samples):
    """Known valid regions in the quantiles (ua, ub) = (a, (b − 2)/2), each with its exact share:
    a disc of radius 0.3 about the centre (share π·0.09), a half-plane ua + ub ≤ 1 (share 1/2),
    d nowhere above ε (share 1)."""
    ua, ub = samples["a"], (samples["b"] - 2.0) / 2.0
    return {"disc": (ua - 0.5) ** 2 + (ub - 0.5) ** 2,
            "half": 0.5 * (ua + ub),
            "always": 0.01 + 0.01 * ua * ub}


EPS = {"disc": RADIUS ** 2, "half": 0.5, "always": 0.05}
EXACT = {"disc": math.pi * RADIUS ** 2, "half": 0.5, "always": 1.0}


@pytest.fixture(scope="module")
def recorded():
    calls = []

    def evaluate(samples):
        calls.append({k: np.array(v) for k, v in samples.items()})
        return analytic(samples)

    return gp_validity_domain(DISTS, evaluate, EPS, seed=3), calls


def test_valid_share_of_known_regions_within_its_uncertainty(recorded):
    dom, _ = recorded
    for key, exact in EXACT.items():
        r = dom[key]
        lo, hi = r["share_bounds"]
        slack = 4 * r["mc_se"]
        assert lo - slack <= exact <= hi + slack, (key, r["share_bounds"], exact)
        assert abs(r["valid_share"] - exact) <= (hi - lo) + slack, (key, r["valid_share"], exact)
        assert r["p_valid_share"] <= r["valid_share"] + 1e-12     # P ≥ 0.9 implies μ ≤ ε
    assert dom["always"]["valid_share"] == 1.0 and dom["always"]["p_valid_share"] == 1.0


def test_held_out_error_is_reported_and_below_eps_on_a_smooth_case(recorded):
    dom, calls = recorded
    hold = calls[1]                              # the second batch: the held-out runs
    fitted = np.concatenate([c["a"] for c in calls[:1] + calls[2:]])
    assert not np.isin(hold["a"], fitted).any()  # never fitted
    for key in EPS:
        h = dom[key]["holdout"]
        assert h["runs"] == hold["a"].size == 32
        assert h["max_abs_error"] is not None and h["rmse"] <= h["max_abs_error"]
        assert h["max_abs_error"] < 0.1 * EPS[key] and h["error_below_epsilon"] is True


def test_adaptive_runs_land_near_the_boundary(recorded):
    dom, calls = recorded
    r = dom["disc"]
    assert r["fit_runs"] == 64 + sum(x["runs_added"] for x in r["rounds"]) and 1 <= len(r["rounds"]) <= 3
    # the rounds stop once no draw is left undecided
    assert all(x["runs_added"] > 0 for x in r["rounds"][:-1])
    first = np.abs(analytic(calls[0])["disc"] - EPS["disc"])
    added = np.abs(np.concatenate([analytic(c)["disc"] for c in calls[2:]]) - EPS["disc"])
    assert added.size > 0 and np.median(added) < 0.2 * np.median(first)
    # the map spans the parameters in their own units and shows the boundary: μ ≤ ε inside the disc
    mp = r["map"]
    assert mp["x"].min() == pytest.approx(0.0, abs=1e-6) and mp["y"].max() == pytest.approx(4.0, abs=1e-6)
    xx, yy = np.meshgrid(mp["x"], (mp["y"] - 2.0) / 2.0)
    inside = (xx - 0.5) ** 2 + (yy - 0.5) ** 2
    far = np.abs(inside - EPS["disc"]) > 0.02
    np.testing.assert_array_equal((mp["mean"] <= EPS["disc"])[far], (inside <= EPS["disc"])[far])


def test_a_rough_d_is_flagged_as_not_below_eps():
    def rough(samples):
        return {"rough": 0.5 + 0.5 * np.sin(60 * samples["a"]) * np.cos(60 * samples["b"])}

    r = gp_validity_domain(DISTS, rough, {"rough": 0.05}, n_initial=16, rounds=0, seed=1)["rough"]
    assert r["holdout"]["max_abs_error"] > 0.05 and r["holdout"]["error_below_epsilon"] is False


def test_length_scales_rank_the_influential_parameter_first():
    dists = {"x": scipy.stats.uniform(), "y": scipy.stats.norm(0, 1), "z": scipy.stats.uniform()}

    def d(s):
        return {"k": 0.2 + 0.5 * s["z"] ** 2 + 0.02 * s["x"]}

    r = gp_validity_domain(dists, d, {"k": 0.4}, rounds=1, seed=2)["k"]
    assert r["map_parameters"][0] == "z"
    assert r["length_scales"]["y"] > r["length_scales"]["z"]


def test_one_parameter_is_refused_and_the_sentence_and_map_render():
    with pytest.raises(ParameterError):
        gp_validity_domain({"a": DISTS["a"]}, analytic, EPS)
    part = {"valid_share": 0.61, "p_valid_share": 0.6, "level": 0.9}
    whole = {"valid_share": 1.0, "p_valid_share": 1.0}
    assert share_sentence("TC1", {"a": part, "b": whole, "c": whole}, {"a": "the rise time"}) == (
        "TC1 is valid on 61 % of the parameter distribution (60 % with probability ≥ 0.9) on the rise "
        "time; for all other metrics over the whole distribution.")
    assert share_sentence("TC2", {"a": whole}) == "TC2 is valid for every metric over the whole distribution."


def test_the_map_figure_renders(recorded):
    dom, _ = recorded
    png = validity_maps([{"label": k, "map": v["map"]} for k, v in dom.items()])
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


# ---------------------------------------------------------------------------- a study, end to end
TWO = """
[uncertain.mu_road]
distribution = "uniform"
loc = 0.3
scale = 0.7
"""
METRICS = ("peak_lat_acc_tractor", "peak_low_speed_offtracking")


@pytest.mark.slow
def test_two_parameter_study_through_run_validity_domain(tmp_path: Path):
    from typer.testing import CliRunner

    from bayesval.campaign import load_study
    from bayesval.cli import app
    from bayesval.study import load_results
    from bayesval.study.sensitivity import study_evaluator

    text = resources.files("bayesval").joinpath("studies", "thesis_90deg_turn.toml").read_text()
    head, rest = text.split("[metrics]", 1)
    body, tail = rest.split("\n\n", 1)
    kept = [line for line in body.splitlines() if line.split("=")[0].strip() in METRICS]
    study = tmp_path / "study.toml"
    study.write_text(head + "[metrics]\n" + "\n".join(kept) + "\n\n" + tail + TWO)
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["run", str(study), "--out", str(out), "--samples", "40", "--workers", "0",
                                   "--draws", "200", "--tune", "200", "--validity-domain"])
    assert res.exit_code == 0, res.output + repr(res.exception)
    doc = load_results(out / "results.json")            # validated by the schema
    report = (out / "report.html").read_text()
    # an independent check of the shares: the models themselves on fresh uniform draws
    loaded = load_study(study)
    rng = np.random.default_rng(7)
    n = 256
    u = rng.random((n, 2))
    d = study_evaluator(loaded)({"payload_fraction": u[:, 0], "mu_road": 0.3 + 0.7 * u[:, 1]})
    for name, tc in doc["test_cases"].items():
        for m in METRICS:
            dom = tc["validity_domain"][m]
            assert dom["method"].startswith("Gaussian-process metamodel")
            assert set(dom) >= {"valid_share", "p_valid_share", "holdout", "length_scales"}
            assert "intervals" not in dom and "map" not in dom
            assert dom["holdout"]["error_below_epsilon"] is (dom["holdout"]["max_abs_error"] < dom["epsilon"])
            direct = float(np.mean(d[("d", name, m)] <= dom["epsilon"]))
            assert abs(direct - dom["valid_share"]) <= 4 * math.sqrt(0.25 / n) + 0.02, (name, m)
        assert f"{name} is valid" in report
    assert "validity domain over two parameters" in report
    assert doc["run"]["wall_seconds"]["validity_domain"] > 0
