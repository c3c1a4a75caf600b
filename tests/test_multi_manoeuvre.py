"""Multi-manoeuvre studies: every manoeuvre per sample, metrics named <manoeuvre>/<metric>."""

from __future__ import annotations

import importlib.resources
import tomllib

import numpy as np
import pytest

from bayesval.campaign.config import StudyConfigError, loads_study, packaged_study
from bayesval.campaign.runner import run_chunk

SUITE = importlib.resources.files("bayesval").joinpath("studies", "iso_pbs_suite.toml").read_text("utf-8")


def _toml_value(v):
    return f'"{v}"' if isinstance(v, str) else repr(v)


def _single(spec_text: str, i: int) -> str:
    """The suite with only its manoeuvre ``i``, written as a single-manoeuvre study."""
    data = tomllib.loads(spec_text)
    m = data["manoeuvres"][i]
    head = spec_text.split("[[manoeuvres]]")[0]
    tail = spec_text[spec_text.index("[differences]"):]
    fields = ", ".join(f"{k} = {_toml_value(v)}" for k, v in m["parameters"].items())
    metrics = "\n".join(f"{k} = {{ epsilon = {v['epsilon']} }}" for k, v in m["metrics"].items())
    return (f"{head}[manoeuvre]\nname = \"{m['name']}\"\n" + "\n".join(
        f"{k} = {_toml_value(v)}" for k, v in m["parameters"].items()) + f"\n\n[metrics]\n{metrics}\n\n{tail}"
        if fields else "")


def test_suite_study_names_metrics_by_manoeuvre():
    study = packaged_study("iso_pbs_suite.toml")
    assert study.metric_keys == ("single-sine/peak_lat_acc_tractor", "single-sine/rearward_amplification",
                                 "single-sine/rearward_amplification_yaw_rate",
                                 "steady-circle/understeer_gradient_tractor", "pulse-steer/yaw_damping_ratio",
                                 "lane-change/high_speed_transient_offtracking",
                                 "constant-steer/high_speed_steady_offtracking",
                                 "pbs-low-speed-turn/peak_low_speed_offtracking",
                                 "pbs-low-speed-turn/swept_path_width", "pbs-low-speed-turn/frontal_swing",
                                 "pbs-low-speed-turn/tail_swing",
                                 "pbs-low-speed-turn/steer_tyre_friction_demand")
    assert study.epsilon["steady-circle/understeer_gradient_tractor"] == 0.10
    assert [p for p, _, _ in study.manoeuvre_runs] == ["single-sine/", "steady-circle/", "pulse-steer/",
                                                       "lane-change/", "constant-steer/",
                                                       "pbs-low-speed-turn/"]


def test_multi_manoeuvre_results_equal_each_manoeuvre_run_alone():
    multi = loads_study(SUITE).with_samples(6)
    together = run_chunk(multi, 0, 6).results
    for i, (prefix, _, keys) in enumerate(multi.manoeuvre_runs):
        alone_study = loads_study(_single(SUITE, i)).with_samples(6)
        alone = run_chunk(alone_study, 0, 6).results
        for var in ("x_I", "x_A", "d", "flags"):
            got = together[var].sel(metric=[prefix + k for k in keys]).values
            np.testing.assert_array_equal(got, alone[var].values, err_msg=f"{prefix} {var}")
        np.testing.assert_array_equal(together["payload_fraction"].values, alone["payload_fraction"].values)


def test_flags_of_a_sample_combine_every_manoeuvre():
    from bayesval.campaign.runner import _combine, _simulate_manoeuvre, sample_values

    study = loads_study(SUITE).with_samples(3)
    labels = np.arange(3)
    samples = sample_values(study, labels)
    _, man, keys = study.manoeuvre_runs[2]
    a = _simulate_manoeuvre(study, man, keys, samples, labels)
    b = _simulate_manoeuvre(study, man, keys, samples, labels)
    b.results["failed_reference"].values[1] = True
    b.results["failure_reason_reference"] = ("sample", np.array(["", "rolled over", ""], dtype=object))
    b.results["validity_reference"].values[2] = 4
    both = _combine([("one/", a), ("two/", b)]).results
    assert list(both["failed_reference"].values) == [False, True, False]
    assert list(both["failure_reason_reference"].values) == ["", "two: rolled over", ""]
    assert list(both["validity_reference"].values) == [0, 0, 4]
    assert list(both["metric"].values) == ["one/yaw_damping_ratio", "two/yaw_damping_ratio"]
    # double Ccy11 is unstable at 100 km/h: no free oscillation to measure, d is NaN (excluded)
    assert np.isnan(a.results["d"].sel(test_case="TC2").values).all()
    assert np.isfinite(a.results["d"].sel(test_case="TC1").values).all()


@pytest.mark.parametrize("change, key, reason", [
    ('[metrics]\npeak_lat_acc_tractor = { epsilon = 0.03 }\n', "metrics", "give either"),
    ('[manoeuvre]\nname = "step-steer"\n', "manoeuvre", "give either"),
])
def test_a_study_gives_one_manoeuvre_or_several(change, key, reason):
    text = SUITE.replace("[differences]", change + "\n[differences]")
    with pytest.raises(StudyConfigError, match=reason) as exc:
        loads_study(text, source="suite.toml")
    assert exc.value.field == key


def test_manoeuvre_errors_name_their_key_and_line():
    bad = SUITE.replace("frequency = 0.4,", "frequency = -0.4,")
    with pytest.raises(StudyConfigError) as exc:
        loads_study(bad, source="suite.toml")
    assert exc.value.field == "manoeuvres[0].parameters.frequency"
    assert exc.value.line == SUITE.splitlines().index(
        next(s for s in SUITE.splitlines() if "frequency = 0.4" in s)) + 1
    bad = SUITE.replace("understeer_gradient_tractor = {", "understeer_gradiant_tractor = {")
    with pytest.raises(StudyConfigError, match="unknown metric") as exc:
        loads_study(bad, source="suite.toml")
    assert exc.value.field == "manoeuvres[1].metrics.understeer_gradiant_tractor"
    twice = SUITE.replace('name = "pulse-steer"', 'name = "steady-circle"')
    with pytest.raises(StudyConfigError, match="unique `label`"):
        loads_study(twice, source="suite.toml")
    labelled = twice.replace('name = "steady-circle"\nparameters = { amplitude',
                             'name = "pulse-steer"\nlabel = "pulse"\nparameters = { amplitude')
    assert "pulse/yaw_damping_ratio" in loads_study(labelled).metric_keys


def test_each_manoeuvre_gets_its_own_final_decision_and_a_row_of_the_table():
    from types import SimpleNamespace

    from bayesval.report.tables import manoeuvre_table
    from bayesval.study.decide import decide_test_case
    from bayesval.study.records import DataSummary, MetricRecord, TestCaseRecord

    def record(key, pe, mc, included=True):
        r = MetricRecord("TC1", key, key, 0.05, DataSummary.of(np.full(20, 0.01), np.ones(20, bool)))
        r.decisive = SimpleNamespace(decision_pe=pe, decision_mc=mc)
        r.included = included
        return r

    metrics = {"sine/rwa": record("sine/rwa", "valid", "valid"),  # labelled below: its symbol heads
               "sine/peak": record("sine/peak", "valid", "inconclusive"),
               "pulse/zeta": record("pulse/zeta", "invalid", "invalid"),
               "pulse/rwa": record("pulse/rwa", "invalid", "invalid", included=False)}
    metrics["sine/rwa"].label = "sine: RWA_ay rearward amplification"
    case = TestCaseRecord("TC1", "", {}, metrics)
    decide_test_case(case)
    assert case.manoeuvres == {"sine": ["sine/rwa", "sine/peak"], "pulse": ["pulse/zeta", "pulse/rwa"]}
    assert case.manoeuvre_decision == {
        "sine": {"parameter_estimation": "accepted", "model_comparison": "inconclusive"},
        "pulse": {"parameter_estimation": "rejected", "model_comparison": "rejected"}}
    table = manoeuvre_table(case)
    assert table.columns == ["Manoeuvre", "RWA_ay", "peak", "zeta", "Manoeuvre decision"]
    assert table.rows[0] == ["sine", "valid", "valid / inconclusive", "", "accepted / inconclusive"]
    assert table.rows[1] == ["pulse", "excluded (invalid)", "", "invalid", "rejected"]
    single = TestCaseRecord("TC1", "", {}, {"rwa": record("rwa", "valid", "valid")})
    decide_test_case(single)
    assert single.manoeuvre_decision == {} and manoeuvre_table(single).rows == []
