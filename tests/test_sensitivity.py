"""Global sensitivity through SALib: the Ishigami function's known indices through the same code
path as a study, a reference whose d depends on one parameter only, and the command."""

from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path

import numpy as np
import pytest
import scipy.stats
from typer.testing import CliRunner

from bayesval.campaign import loads_study
from bayesval.cli import app
from bayesval.errors import ParameterError
from bayesval.study.sensitivity import morris_indices, sobol_indices, study_sensitivity

ROOT = Path(__file__).resolve().parents[1]
A, B = 7.0, 0.1


def ishigami(s):
    return {"y": np.sin(s["x1"]) + A * np.sin(s["x2"]) ** 2 + B * s["x3"] ** 4 * np.sin(s["x1"])}


def ishigami_indices():
    """Closed form (Ishigami & Homma 1990; Sobol' & Levitan 1999) for x_i ~ U(−π, π)."""
    v1 = 0.5 * (1 + B * math.pi**4 / 5) ** 2
    v2 = A**2 / 8
    v13 = B**2 * math.pi**8 * (1 / 18 - 1 / 50)
    v = v1 + v2 + v13
    return {"x1": (v1 / v, (v1 + v13) / v), "x2": (v2 / v, v2 / v), "x3": (0.0, v13 / v)}


DISTS = {f"x{i}": scipy.stats.uniform(-math.pi, 2 * math.pi) for i in (1, 2, 3)}


def test_sobol_indices_of_ishigami_match_the_closed_form_within_their_intervals():
    got = sobol_indices(DISTS, ishigami, 4096, seed=1)["y"]
    for name, (s1, st) in ishigami_indices().items():
        g = got[name]
        assert abs(g["S1"] - s1) <= g["S1_conf"], (name, g, s1)
        assert abs(g["ST"] - st) <= g["ST_conf"], (name, g, st)
        assert 0 < g["S1_conf"] < 0.05 and 0 < g["ST_conf"] < 0.05


def test_morris_mu_star_of_ishigami_x2_is_its_closed_form():
    got = morris_indices(DISTS, ishigami, 100, seed=2)["y"]
    # 4 levels on [−π, π]: −π, −π/3, π/3, π, where sin² is 0, 3/4, 3/4, 0; a step of Δ = 2/3 (SALib's
    # num_levels / (2 (num_levels − 1))) always joins a 0 and a 3/4, and x2 enters additively:
    # every elementary effect of x2 is ±7 · (3/4) / (2/3)
    assert got["x2"]["mu_star"] == pytest.approx(A * 0.75 / (2 / 3), rel=1e-12)
    assert got["x1"]["mu_star"] > 0 and got["x3"]["mu_star"] > 0


def test_sobol_needs_a_power_of_two():
    with pytest.raises(ParameterError) as err:
        sobol_indices(DISTS, ishigami, 100)
    assert "power of 2" in err.value.reason


PLUGIN = '''
class PayloadOnly(SingleTrackReference):
    """The example reference, also accepting a parameter it ignores: its d depends on the payload only."""

    uncertain = frozenset({"payload_fraction", "ignored"})

    def simulate(self, samples, manoeuvre, dt=0.01):
        samples = {k: v for k, v in samples.items() if k != "ignored"}
        return super().simulate(samples, manoeuvre, dt)
'''


def plugin_study(tmp_path: Path, samples: int = 4) -> str:
    src = (ROOT / "examples" / "custom_reference.py").read_text()
    (tmp_path / "payload_only.py").write_text(src + PLUGIN)
    text = textwrap.dedent(f"""\
        name = "plugin"
        seed = 5
        samples = {samples}
        chunk_size = 600
        [reference]
        model = "payload_only.py:PayloadOnly"
        [reference.params]
        Ccy12 = 6.5
        [manoeuvre]
        name = "ninety-degree-turn"
        t0 = 0.5
        t1 = 1.5
        t2 = 4.0
        t3 = 5.0
        duration = 6.0
        [[test_cases]]
        name = "TC1"
        [uncertain.payload_fraction]
        distribution = "uniform"
        [uncertain.ignored]
        distribution = "norm"
        [metrics]
        peak_yaw_rate_tractor = {{ epsilon = 0.05 }}
        peak_lat_acc_trailer = {{ epsilon = 0.05 }}
        """)
    (tmp_path / "study.toml").write_text(text)
    return text


def test_a_reference_whose_d_depends_on_one_parameter_gives_it_the_whole_total_index(tmp_path):
    study = loads_study(plugin_study(tmp_path), source="study.toml", base_dir=tmp_path)
    res = study_sensitivity(study, "sobol", 128)
    assert res["runs"] == 128 * 4
    for metric, v in res["indices"]["TC1"].items():
        assert v["payload_fraction"]["ST"] >= 0.95, (metric, v)
        assert abs(v["ignored"]["ST"]) <= 0.01, (metric, v)
    assert set(res["x_I"]) == set(study.metric_keys)
    assert set(res["x_A"]["TC1"]) == set(study.metric_keys)


def test_the_command_writes_json_and_figure(tmp_path):
    plugin_study(tmp_path)
    out = tmp_path / "out"
    r = CliRunner().invoke(app, ["sensitivity", str(tmp_path / "study.toml"), "--out", str(out),
                                 "--method", "morris", "--samples", "8"])
    assert r.exit_code == 0, r.output
    data = json.loads((out / "sensitivity.json").read_text())
    assert data["method"] == "morris" and data["runs"] == 8 * 3
    assert set(data["indices"]["TC1"]["peak_yaw_rate_tractor"]) == {"payload_fraction", "ignored"}
    assert (out / "sensitivity.png").read_bytes()[:4] == b"\x89PNG"
    r = CliRunner().invoke(app, ["sensitivity", str(tmp_path / "study.toml"), "--out", str(out),
                                 "--method", "fast"])
    assert r.exit_code != 0 and "fast" in r.output
