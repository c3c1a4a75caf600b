"""The statistics of the default study, pinned: the analysis of the packaged thesis study's 24 datasets of
d (``tests/data/demo_d.npz``; ``load_study()``, Table 5.1/5.2, uncalibrated: ``bayesval run`` of
``bayesval/studies/thesis_90deg_turn.toml``, which is the calibrated demo's thesis-table-5.1 case too)
gives the deciding functional's HDIs, P(H0 | d), log10 B01 and decisions, the
thesis's families, HDIs, P(θ ≤ ε | d), log10 B01 and decisions, and the final decisions stored in
``tests/data/demo_summary.json`` (written from that run's results.json by ``scripts/demo_summary.py``).

A change to the statistics that moves these numbers must say why, and regenerate the summary.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from bayesval.campaign import load_study
from bayesval.study import StudyInfo, analyse_campaign

pytestmark = pytest.mark.slow
DATA = Path(__file__).parent / "data"


def demo_campaign() -> xr.Dataset:
    """The default demo's campaign as the analysis sees it: d (sample, test_case, metric)."""
    arrays = np.load(DATA / "demo_d.npz")
    keys = [k for k in arrays.files if "/" in k]
    tcs = list(dict.fromkeys(k.split("/")[0] for k in keys))
    metrics = list(dict.fromkeys(k.split("/")[1] for k in keys))
    d = np.stack([np.stack([arrays[f"{tc}/{m}"] for m in metrics], axis=-1) for tc in tcs], axis=1)
    return xr.Dataset({"d": (("sample", "test_case", "metric"), d),
                       "payload_fraction": ("sample", arrays["payload_fraction"])},
                      coords={"test_case": tcs, "metric": metrics})


@pytest.fixture(scope="module")
def analysed(tmp_path_factory):
    info = StudyInfo.from_study(load_study())
    return analyse_campaign(demo_campaign(), info, tmp_path_factory.mktemp("pinned"))


def test_the_default_demo_keeps_its_numbers(analysed):
    expected = json.loads((DATA / "demo_summary.json").read_text())
    for tc, case in expected.items():
        for key, want in case["metrics"].items():
            m = analysed[tc].metrics[key]
            where = f"{tc} {key}"
            assert m.likelihood.family == want["family"], where
            pe, mc = m.parameter_estimation, m.model_comparison
            assert pe.decision == want["pe_decision"], where
            assert mc.decision == want["mc_decision"], where
            assert np.allclose(pe.hdi, want["hdi"], rtol=1e-9, atol=1e-12), where
            assert pe.p_h0 == pytest.approx(want["p_h0"], rel=1e-9, abs=1e-12), where
            assert mc.log10_bf01 == pytest.approx(want["log10_bf01"], rel=1e-9), where
            f, fw = m.decisive, want["functional"]
            got = (f.name, f.family, f.decision_pe, f.decision_mc)
            assert got == (fw["name"], fw["family"], fw["decision_pe"], fw["decision_mc"]), where
            assert np.allclose(f.hdi, fw["hdi"], rtol=1e-9, atol=1e-12), where
            assert f.p_h0 == pytest.approx(fw["p_h0"], rel=1e-9, abs=1e-12), where
            assert f.log10_bf01 == pytest.approx(fw["log10_bf01"], rel=1e-9), where
        assert analysed[tc].decision == case["decision"], tc
        assert analysed[tc].thesis_decision == case["thesis_decision"], tc
