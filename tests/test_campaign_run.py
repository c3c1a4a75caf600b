"""Campaign runner, storage and execution: invariants, chunk/worker independence, resume after SIGKILL."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from bayesval.campaign import load_campaign, load_nominal, load_timeseries, loads_study, run_campaign
from bayesval.campaign.differences import FLAG_NONFINITE_REF
from bayesval.campaign.storage import CHUNK_DIR, chunk_path
from bayesval.errors import ParameterError

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "custom_reference.py"
METRICS = (
    "peak_yaw_rate_tractor",
    "peak_lat_acc_trailer",
    "rearward_amplification",
    "rise_time_lat_acc_tractor",
    "peak_low_speed_offtracking",
)


def study_text(
    samples: int = 40,
    reference: str = f"{EXAMPLE}:SingleTrackReference",
    ref_params: str = "",
    timeseries: str = "",
) -> str:
    metrics = "\n".join(f"{m} = {{ epsilon = 0.05 }}" for m in METRICS)
    return (
        textwrap.dedent(f"""\
        name = "test-study"
        seed = 1234
        samples = {samples}
        chunk_size = 16
        [reference]
        model = "{reference}"
        [reference.params]
        {ref_params}
        [manoeuvre]
        name = "ninety-degree-turn"
        [[test_cases]]
        name = "TC1"
        [[test_cases]]
        name = "TC2"
        overrides = {{ Ccy11 = 10.64 }}
        [uncertain.payload_fraction]
        distribution = "uniform"
        [metrics]
        """)
        + metrics
        + "\n"
        + textwrap.dedent(f"""\
        [timeseries]
        nominal = {{ payload_fraction = 0.0 }}
        {timeseries}
        """)
    )


@pytest.fixture(scope="module")
def study():
    return loads_study(study_text(), source="test-study.toml")


@pytest.fixture(scope="module")
def baseline(study, tmp_path_factory) -> xr.Dataset:
    """The reference result: in this process, chunks of 16."""
    return run_campaign(study, tmp_path_factory.mktemp("base"), workers=0, progress=False)


def _same(a: xr.Dataset, b: xr.Dataset) -> None:
    for name in ("x_I", "x_A", "d", "flags", "payload_fraction", "m_add1", "m_add2"):
        xr.testing.assert_identical(a[name], b[name])


def test_dataset_layout_and_invariants(study, baseline):
    ds = baseline
    assert ds.sizes == {"sample": 40, "test_case": 2, "metric": len(METRICS)}
    assert list(ds["test_case"].values) == ["TC1", "TC2"] and list(ds["metric"].values) == list(METRICS)
    assert ds["x_A"].dims == ("sample", "test_case", "metric") and ds["x_I"].dims == ("sample", "metric")
    # Eq. 4.1 recomputed from the stored metrics
    expect = np.abs(ds["x_A"] - ds["x_I"]) / np.abs(ds["x_I"])
    np.testing.assert_allclose(ds["d"].values, expect.transpose(*ds["d"].dims).values, rtol=1e-15)
    # TC1 of this study is the reference model's own parameter set: d is exactly zero
    assert np.all(ds["d"].sel(test_case="TC1").values == 0.0)
    # doubling Ccy11 changes the response: every peak metric differs
    assert np.all(ds["d"].sel(test_case="TC2", metric="peak_yaw_rate_tractor").values > 0.05)
    assert np.all(ds["flags"].values == 0) and not ds["failed_reference"].any()
    # payload on the semitrailer: part of it rests on the tractor through the king pin (§4.2)
    p = ds["payload_fraction"].values
    np.testing.assert_allclose(ds["m_add1"] + ds["m_add2"], 24000.0 * p, rtol=1e-12)
    assert np.all((ds["m_add1"].values > 0) == (p > 0))
    np.testing.assert_allclose(ds["epsilon"].values, 0.05)


def test_metrics_equal_a_direct_simulation(study, baseline):
    """x_I and x_A of one sample match running the models by hand, as §4.2 describes."""
    sys.path.insert(0, str(EXAMPLE.parent))
    try:
        from custom_reference import SingleTrackReference
    finally:
        sys.path.pop(0)
    from bayesval.metrics import compute_metrics
    from bayesval.vehicles.inputs import DriveInputs
    from bayesval.vehicles.single_track import simulate_abstract

    k = 17
    p = float(baseline["payload_fraction"].sel(sample=k))
    ref = SingleTrackReference().simulate({"payload_fraction": np.array([p])}, study.manoeuvre, 0.01)
    x_i = compute_metrics(ref, study.manoeuvre)
    run = simulate_abstract(
        study.test_case_params()["TC2"], study.manoeuvre, dt=0.01, inputs=DriveInputs.from_run(ref)
    )
    x_a = compute_metrics(run, study.manoeuvre)
    for m in METRICS:
        assert float(baseline["x_I"].sel(sample=k, metric=m)) == pytest.approx(float(x_i[m][0]), rel=1e-12)
        assert float(baseline["x_A"].sel(sample=k, metric=m, test_case="TC2")) == pytest.approx(
            float(x_a[m][0]), rel=1e-12
        )


def test_nominal_run_and_timeseries(study, baseline, tmp_path):
    out = tmp_path / "c"
    run_campaign(study, out, workers=0, progress=False, chunk_size=40)
    nominal = load_nominal(out)
    assert float(nominal["payload_fraction"]) == 0.0 and float(nominal["m_add1"]) == 0.0
    assert nominal["d"].dims == ("test_case", "metric")
    ref_ts = load_timeseries(out, "reference", nominal=True)
    assert ref_ts["yaw_rate1"].dims == ("time",) and ref_ts.sizes["time"] == 1701
    kept = load_timeseries(out, "TC2")
    assert kept.sizes["sample"] == 5  # default "auto": 5 spread samples
    p = baseline["payload_fraction"].sel(sample=kept["sample"]).values
    all_p = baseline["payload_fraction"].values
    assert p.min() == all_p.min() and p.max() == all_p.max()
    np.testing.assert_allclose(kept["m_add2"].values, baseline["m_add2"].sel(sample=kept["sample"]).values)


def test_same_numbers_whatever_the_chunk_size(study, baseline, tmp_path):
    ds = run_campaign(study, tmp_path, workers=0, progress=False, chunk_size=40)
    _same(ds, baseline)  # baseline: chunks of 16; below: chunks of 7 and 5
    assert len(list((tmp_path / CHUNK_DIR).glob("chunk-*.nc"))) == 1


def test_same_numbers_with_one_and_two_dask_workers(study, baseline, tmp_path):
    from distributed import LocalCluster

    first = baseline.isel(sample=slice(0, 24))
    one = run_campaign(
        study, tmp_path / "one", samples=24, workers=1, processes=False, progress=False, chunk_size=7
    )
    _same(one, first)
    with LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=False,
        host="127.0.0.1",
        protocol="tcp://",
        dashboard_address=None,
    ) as cluster:
        two = run_campaign(
            study,
            tmp_path / "two",
            samples=24,
            scheduler=cluster.scheduler_address,
            progress=False,
            chunk_size=5,
        )
    _same(two, first)


@pytest.mark.slow
def test_local_process_workers(study, baseline, tmp_path):
    ds = run_campaign(study, tmp_path, samples=12, workers=2, processes=True, progress=False, chunk_size=5)
    _same(ds, baseline.isel(sample=slice(0, 12)))


def test_fewer_samples_are_a_prefix(study, baseline, tmp_path):
    ds = run_campaign(study, tmp_path, samples=25, workers=0, progress=False)
    _same(ds, baseline.isel(sample=slice(0, 25)))


def test_resume_refuses_chunks_computed_by_another_version_of_the_models(study, tmp_path, monkeypatch):
    from bayesval.campaign import config

    run_campaign(study, tmp_path, samples=8, workers=0, progress=False)
    monkeypatch.setattr(config, "code_fingerprint", lambda: "edited vehicle model")
    with pytest.raises(ParameterError, match="another version of the models"):
        run_campaign(study, tmp_path, samples=8, workers=0, progress=False, resume=True)


def test_code_fingerprint_covers_the_vehicle_models():
    from pathlib import Path

    from bayesval.campaign import config

    root = Path(config.__file__).resolve().parents[1]
    assert "vehicles" in config._NUMBER_SOURCES and (root / "vehicles" / "reference" / "kernel.py").is_file()
    assert len(config.code_fingerprint()) == 64


def test_existing_folder_needs_resume_and_the_same_study(study, tmp_path):
    run_campaign(study, tmp_path, samples=8, workers=0, progress=False)
    with pytest.raises(ParameterError, match="--resume"):
        run_campaign(study, tmp_path, samples=8, workers=0, progress=False)
    again = run_campaign(study, tmp_path, samples=8, workers=0, progress=False, resume=True)  # nothing to do
    assert again.sizes["sample"] == 8
    other = loads_study(study_text().replace("seed = 1234", "seed = 99"))
    with pytest.raises(ParameterError, match="another study"):
        run_campaign(other, tmp_path, samples=8, workers=0, progress=False, resume=True)
    with pytest.raises(ParameterError, match="8 samples"):
        run_campaign(study, tmp_path, samples=9, workers=0, progress=False, resume=True)


def test_missing_chunk_is_recomputed_and_temporaries_ignored(study, baseline, tmp_path):
    run_campaign(study, tmp_path, workers=0, progress=False)
    chunk_path(tmp_path, 1).unlink()
    half = tmp_path / CHUNK_DIR / ".chunk-000001.nc.tmp-12345"
    half.write_bytes(b"half a file")  # what a kill during a write leaves behind
    with pytest.raises(ParameterError, match="incomplete"):
        load_campaign(tmp_path)
    assert load_campaign(tmp_path, allow_partial=True).sizes["sample"] == 40 - 16
    seen = []
    ds = run_campaign(study, tmp_path, workers=0, progress=False, resume=True, on_chunk=seen.append)
    assert seen == [1] and not half.exists()
    _same(ds, baseline)


KILL_SCRIPT = """
import sys, time
from bayesval.campaign import loads_study, run_campaign
study = loads_study(open(sys.argv[1]).read())
run_campaign(study, sys.argv[2], workers=0, progress=False, chunk_size=4, on_chunk=lambda k: time.sleep(0.4))
"""


def test_sigkill_mid_run_then_resume_equals_uninterrupted(study, baseline, tmp_path):
    toml = tmp_path / "study.toml"
    toml.write_text(study_text())
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-c", KILL_SCRIPT, str(toml), str(out)], cwd=tmp_path)
    deadline = time.monotonic() + 240
    try:
        while not list((out / CHUNK_DIR).glob("chunk-*.nc")):
            assert proc.poll() is None, "campaign ended before it could be killed"
            assert time.monotonic() < deadline, "no chunk written in time"
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    written = sorted(p.name for p in (out / CHUNK_DIR).glob("chunk-*.nc"))
    assert 1 <= len(written) < 10
    with pytest.raises(ParameterError, match="incomplete"):
        load_campaign(out)
    seen = []
    ds = run_campaign(study, out, workers=0, progress=False, resume=True, on_chunk=seen.append)
    assert len(seen) == 10 - len(written)  # only the missing chunks were computed
    _same(ds, baseline)


class _FailingReference:
    """Wraps the example reference and marks samples with p > 0.8 as diverged (NaN series)."""

    def __init__(self, **kw):
        sys.path.insert(0, str(EXAMPLE.parent))
        from custom_reference import SingleTrackReference

        sys.path.pop(0)
        self.inner = SingleTrackReference(**kw)
        self.uncertain = self.inner.uncertain

    def simulate(self, samples, manoeuvre, dt=0.01):
        run = self.inner.simulate(samples, manoeuvre, dt)
        bad = np.asarray(samples["payload_fraction"]) > 0.8
        for name in run.data_vars:  # as outputs.make_dataset promises: every series NaN after the failure
            if run[name].dims == ("sample", "time"):
                values = np.array(run[name].values)
                values[bad, 900:] = np.nan
                run[name] = (run[name].dims, values, run[name].attrs)
        run["failed"].values[bad] = True
        run["failure_reason"].values[bad] = "state became non-finite at t = 9 s"
        return run


def test_diverged_reference_samples_are_excluded_and_counted(tmp_path, baseline):
    text = study_text(reference=f"{Path(__file__).resolve()}:_FailingReference")
    study = loads_study(text)
    ds = run_campaign(study, tmp_path, workers=0, progress=False)
    bad = baseline["payload_fraction"].values > 0.8
    assert bad.any()
    assert np.array_equal(ds["failed_reference"].values, bad)
    f = ds["flags"].sel(metric="peak_yaw_rate_tractor").values
    assert np.all((f[bad] & FLAG_NONFINITE_REF) != 0) and np.all(f[~bad] == 0)
    assert np.all(np.isnan(ds["d"].values[bad]))
    np.testing.assert_array_equal(ds["d"].values[~bad], baseline["d"].values[~bad])
    # the abstract model is not driven by unusable inputs: flagged with the reason, the rest completes
    assert np.array_equal(ds["failed_abstract"].sel(test_case="TC2").values, bad)
    assert "reference run of this sample failed" in str(ds["failure_reason_abstract"].values[bad][0, 0])
    assert str(ds["failure_reason_reference"].values[bad][0]).startswith("state became non-finite")
    from bayesval.campaign.differences import summarise

    s = summarise(ds["d"], ds["flags"])
    assert np.all(s["excluded"].values == bad.sum()) and np.all(s["n"].values == (~bad).sum())


def test_unknown_uncertain_parameter_and_bad_plugin(tmp_path):
    text = study_text().replace("[uncertain.payload_fraction]", "[uncertain.tyre_pressure]")
    text = text.replace("nominal = { payload_fraction = 0.0 }", "")
    with pytest.raises(ParameterError, match="tyre_pressure") as info:
        run_campaign(loads_study(text, source="s.toml"), tmp_path / "a", workers=0, progress=False)
    assert "s.toml, line" in str(info.value)
    with pytest.raises(ParameterError, match="has no class Nope"):
        run_campaign(
            loads_study(study_text(reference=f"{EXAMPLE}:Nope")), tmp_path / "b", workers=0, progress=False
        )
    with pytest.raises(ParameterError, match="cannot import"):
        run_campaign(
            loads_study(study_text(reference="no_such_module_xyz:Model")),
            tmp_path / "c",
            workers=0,
            progress=False,
        )
    with pytest.raises(ParameterError, match="payload_mass"):
        run_campaign(
            loads_study(study_text(ref_params="payload_mass = -1.0")),
            tmp_path / "d",
            workers=0,
            progress=False,
        )


def test_uncertain_abstract_parameter_reaches_both_models(tmp_path):
    """An uncertain name that is an AbstractParams field goes to the abstract model per sample."""
    text = study_text(samples=6) + textwrap.dedent("""\
        [uncertain.Ccy12]
        distribution = "uniform"
        loc = 5.0
        scale = 2.0
        """)
    ds = run_campaign(loads_study(text), tmp_path, workers=0, progress=False)
    assert "Ccy12" in ds and np.all((ds["Ccy12"] >= 5) & (ds["Ccy12"] <= 7))
    # the reference keeps its own Ccy12 = 6.13, so even TC1 now differs from it
    assert np.all(ds["d"].sel(test_case="TC1", metric="peak_yaw_rate_tractor").values > 0)


@pytest.mark.slow
def test_a_lost_worker_does_not_lose_the_campaign(study, baseline, tmp_path):
    """One of two workers dies after the first stored chunk; Dask reruns its chunks on the other."""
    from distributed import LocalCluster

    lost = []

    with LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=False,
        host="127.0.0.1",
        protocol="tcp://",
        dashboard_address=None,
    ) as cluster:

        def lose_a_worker(k: int) -> None:
            if not lost:
                name, worker = next(iter(cluster.workers.items()))
                lost.append(name)
                cluster.sync(worker.close)

        ds = run_campaign(
            study,
            tmp_path,
            samples=24,
            scheduler=cluster.scheduler_address,
            progress=False,
            chunk_size=4,
            on_chunk=lose_a_worker,
        )
        assert len(cluster.scheduler.workers) == 1
    assert lost
    _same(ds, baseline.isel(sample=slice(0, 24)))
