"""A campaign on Dask when the cluster fails it: a scheduler that does not answer is one error line
after the documented wait; a lost worker is reported; a cluster left without workers stops the
campaign after the documented timeout, saying what is stored and how to resume; a killed and
restarted worker changes no number."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import xarray as xr
from typer.testing import CliRunner

from bayesval.campaign import execution, loads_study, run_campaign
from bayesval.campaign.storage import CampaignStore
from bayesval.cli import app

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_campaign_run import study_text  # noqa: E402

SAMPLES, CHUNK = 12, 4


class Recorder:
    """A Progress that keeps its warnings."""

    def __init__(self) -> None:
        self.warnings: list[str] = []

    def start(self, stage, total=None, done=0):
        pass

    def advance(self, stage, n=1, note=""):
        pass

    def finish(self, stage, seconds):
        pass

    def warn(self, stage, message):
        self.warnings.append(f"{stage}: {message}")


@pytest.fixture(scope="module")
def study():
    return loads_study(study_text(samples=SAMPLES), source="s.toml")


@pytest.fixture(scope="module")
def baseline(study, tmp_path_factory) -> xr.Dataset:
    return run_campaign(study, tmp_path_factory.mktemp("base"), workers=0, progress=False, chunk_size=CHUNK)


def _same(a: xr.Dataset, b: xr.Dataset) -> None:
    for name in ("x_I", "x_A", "d", "flags", "payload_fraction", "m_add1", "m_add2"):
        xr.testing.assert_identical(a[name], b[name])


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_scheduler_that_does_not_answer_is_one_line_after_the_documented_wait(tmp_path, monkeypatch):
    monkeypatch.setattr(execution, "CONNECT_TIMEOUT", 1.0)
    study = tmp_path / "s.toml"
    study.write_text(study_text(samples=4))
    address = f"tcp://127.0.0.1:{_free_port()}"  # nothing listens there
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["campaign", str(study), "--out", str(out), "--scheduler", address])
    assert res.exit_code == 2, res.output
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    for needle in (address, "no Dask scheduler answered within 1 s", "--scheduler"):
        assert needle in lines[0], needle
    # the cause as Dask gives it: refused at once, or (on a loaded machine) no answer within the wait
    assert any(cause in lines[0] for cause in ("Connection refused", "Timed out", "TimeoutError")), lines[0]
    assert "Traceback" not in res.output and res.stdout == ""
    assert not out.exists()  # connected before anything is written


@pytest.fixture
def scheduler():
    """A scheduler without workers in this process, and a starter of worker processes without a
    nanny (a killed one stays dead)."""
    from distributed import LocalCluster

    workers: list[subprocess.Popen] = []
    with LocalCluster(n_workers=0, processes=False, host="127.0.0.1", protocol="tcp://",
                      dashboard_address=None) as cluster:

        def start_worker() -> subprocess.Popen:
            proc = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker",
                                     cluster.scheduler_address, "--no-nanny", "--nthreads", "1"],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            workers.append(proc)
            return proc

        yield cluster.scheduler_address, start_worker
        for proc in workers:
            if proc.poll() is None:
                proc.kill()
            proc.wait(timeout=30)


@pytest.mark.slow
def test_the_last_worker_lost_stops_the_campaign_with_what_to_do(study, baseline, scheduler, tmp_path,
                                                                 monkeypatch):
    address, start_worker = scheduler
    worker = start_worker()
    write_chunk = CampaignStore.write_chunk

    def write_then_kill(self, k, result):  # the worker dies once the first chunk is stored
        write_chunk(self, k, result)
        if worker.poll() is None:
            os.kill(worker.pid, signal.SIGKILL)

    monkeypatch.setattr(CampaignStore, "write_chunk", write_then_kill)
    monkeypatch.setattr(execution, "WORKER_TIMEOUT", 2.0)
    toml = tmp_path / "s.toml"
    toml.write_text(study_text(samples=SAMPLES))
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["campaign", str(toml), "--out", str(out), "--scheduler", address,
                                   "--chunk-size", str(CHUNK), "--no-progress"])
    assert res.exit_code == 2, res.output
    lines = res.stderr.splitlines()
    assert "Traceback" not in res.output and res.stdout == ""
    assert any(line.startswith("campaign: Dask worker tcp://") and "was lost" in line for line in lines[:-1])
    error = lines[-1]
    assert error.startswith("error: ") and "Dask cluster at " + address in error
    for needle in ("no worker for", "the limit is 2 s", f"1 of {SAMPLES // CHUNK} chunks", f"stored in {out}",
                   "--resume"):
        assert needle in error, needle
    monkeypatch.setattr(CampaignStore, "write_chunk", write_chunk)
    resumed = run_campaign(study, out, workers=0, progress=False, resume=True)  # the folder is resumable
    _same(resumed, baseline)


@pytest.mark.slow
def test_a_killed_and_restarted_worker_is_reported_and_changes_no_number(study, baseline, tmp_path):
    from distributed import default_client

    killed: list[int] = []

    def kill_the_worker(k: int) -> None:  # its nanny starts a new one
        if not killed:
            for pid in default_client().run(os.getpid).values():
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)

    rec = Recorder()
    ds = run_campaign(study, tmp_path, workers=1, chunk_size=CHUNK, progress=rec, on_chunk=kill_the_worker)
    assert killed and ds.sizes["sample"] == SAMPLES
    _same(ds, baseline)
    assert any("Dask worker tcp://" in w and "was lost" in w for w in rec.warnings), rec.warnings
