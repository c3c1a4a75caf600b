"""Progress reporting: the campaign reports through the protocol (no rich in the campaign), one
renderer draws every stage, a resumed campaign reports the stored total, and the campaign's
chunk size and resume options behave as documented."""

from __future__ import annotations

import io
import subprocess
import sys
from pathlib import Path

import pytest
from rich.console import Console
from typer.testing import CliRunner

from bayesval.campaign import loads_study, run_campaign
from bayesval.campaign.storage import chunk_path
from bayesval.cli import app
from bayesval.errors import ParameterError
from bayesval.progress import NullProgress, Progress, RichProgress, reporting

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_campaign_run import study_text  # noqa: E402


class Recorder:
    """A Progress that records its calls."""

    def __init__(self) -> None:
        self.calls: list[tuple] = []

    def start(self, stage, total=None, done=0):
        self.calls.append(("start", stage, total, done))

    def advance(self, stage, n=1, note=""):
        self.calls.append(("advance", stage, n))

    def finish(self, stage, seconds):
        self.calls.append(("finish", stage))


def console(terminal: bool) -> Console:
    return Console(file=io.StringIO(), force_terminal=terminal, width=150, color_system=None)


@pytest.fixture(scope="module")
def study():
    return loads_study(study_text(samples=10), source="s.toml")


def test_the_campaign_reports_start_advances_and_finish(study, tmp_path):
    rec = Recorder()
    run_campaign(study, tmp_path, workers=0, progress=rec, chunk_size=4)
    assert rec.calls[0] == ("start", "campaign", 10, 0)
    assert [c[2] for c in rec.calls if c[0] == "advance"] == [4, 4, 2]  # chunks [0,4) [4,8) [8,10)
    assert rec.calls[-1] == ("finish", "campaign") and len(rec.calls) == 5


def test_resume_reports_the_stored_total_and_needs_no_samples(tmp_path):
    study = loads_study(study_text(samples=6), source="s.toml")
    run_campaign(study, tmp_path, samples=10, workers=0, progress=False, chunk_size=4)
    chunk_path(tmp_path, 1).unlink()  # an interrupted campaign: samples [4, 8) missing
    rec = Recorder()
    ds = run_campaign(study, tmp_path, workers=0, progress=rec, resume=True)  # no samples=10 again
    assert ds.sizes["sample"] == 10
    assert rec.calls[0] == ("start", "campaign", 10, 6)
    assert [c for c in rec.calls if c[0] == "advance"] == [("advance", "campaign", 4)]
    with pytest.raises(ParameterError, match="has 10 samples"):  # a different count is still refused
        run_campaign(study, tmp_path, samples=12, workers=0, progress=False, resume=True)


@pytest.mark.parametrize("size", [0, -3])
def test_a_chunk_size_below_one_is_an_error_not_the_default(study, tmp_path, size):
    for resume in (False, True):
        with pytest.raises(ParameterError, match="chunk_size") as info:
            run_campaign(study, tmp_path, workers=0, progress=False, chunk_size=size, resume=resume)
        assert info.value.value == size and info.value.source == "--chunk-size"
    assert not (tmp_path / "manifest.json").exists()


def test_the_campaign_module_does_not_load_rich(study, tmp_path):
    code = (
        "import sys\n"
        "from bayesval.campaign import loads_study, run_campaign\n"
        f"run_campaign(loads_study({study_text(samples=3)!r}), {str(tmp_path)!r}, workers=0,"
        " progress=False)\n"
        "assert not [m for m in sys.modules if m == 'rich' or m.startswith('rich.')], 'rich loaded'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=300)


def test_null_and_rich_progress_satisfy_the_protocol():
    def use(p: Progress) -> None:
        p.start("x", 2)
        p.advance("x")
        p.finish("x", 0.1)

    use(NullProgress())
    use(RichProgress(console(False)))


def test_off_a_terminal_one_line_per_finished_stage():
    con = console(False)
    with RichProgress(con) as bars:
        bars.start("campaign", 1000)
        bars.start("campaign", 40, done=10)  # the campaign, nested, knows the stored total
        bars.advance("campaign", 30)
        bars.finish("campaign", 2.04)
        bars.finish("campaign", 2.5)  # the study finishing it again changes nothing
        bars.start("report")
        bars.finish("report", 0.5)
        bars.start("analysis", 24)  # left running: closed by the with block, no line
    assert con.file.getvalue() == "✓ campaign (40 samples) 2.0 s\n✓ report 0.5 s\n"


def test_on_a_terminal_bars_with_totals_and_a_spinner_without():
    con = console(True)
    bars = RichProgress(con)
    bars.start("campaign", 100)
    bars.advance("campaign", 50, "chunk 1")
    bars.close()
    bars.start("report", None)
    bars.finish("report", 1.0)
    text = con.file.getvalue()
    assert "50/100" in text and "samples/s" in text
    assert "/?" not in text and "✓ report 1.0 s" in text  # no "0/?" for a stage without a total


def test_reporting_resolves_booleans():
    with reporting(False) as p:
        assert isinstance(p, NullProgress)
    with reporting(True) as p:
        assert isinstance(p, RichProgress)
    full = NullProgress()
    with reporting(full) as p:
        assert p is full
    with reporting(False, warnings=True) as p:  # the command line's --no-progress: warnings only
        assert isinstance(p, RichProgress) and not p.bars


def test_a_progress_without_warn_still_works_and_its_warnings_go_to_warnings():
    rec = Recorder()  # written before the protocol had warn
    with reporting(rec) as p:
        p.start("campaign", 2)
        with pytest.warns(RuntimeWarning, match="campaign: a worker was lost"):
            p.warn("campaign", "a worker was lost")
        p.finish("campaign", 0.1)
    assert rec.calls == [("start", "campaign", 2, 0), ("finish", "campaign")]


def test_warnings_are_printed_with_or_without_bars():
    for bars in (True, False):
        con = console(False)
        with RichProgress(con, bars=bars) as p:
            p.start("campaign", 10)
            p.warn("campaign", "Dask worker tcp://127.0.0.1:1 was lost")
            p.finish("campaign", 1.0)
        lines = con.file.getvalue().splitlines()
        assert lines[0] == "campaign: Dask worker tcp://127.0.0.1:1 was lost"
        assert lines[1:] == (["✓ campaign (10 samples) 1.0 s"] if bars else [])


def test_cli_resume_without_samples_reports_the_stored_count(tmp_path):
    study = tmp_path / "s.toml"
    study.write_text(study_text(samples=6))
    out = tmp_path / "o"
    res = CliRunner().invoke(app, ["campaign", str(study), "-o", str(out), "-n", "8", "--chunk-size", "4"])
    assert res.exit_code == 0, res.output
    assert res.stderr.startswith("✓ campaign (8 samples)")
    chunk_path(out, 1).unlink()
    res = CliRunner().invoke(app, ["campaign", str(study), "-o", str(out), "--resume"])
    assert res.exit_code == 0, res.output
    assert res.stderr.startswith("✓ campaign (8 samples)") and "8 samples × 2 test cases" in res.stdout
    res = CliRunner().invoke(app, ["campaign", str(study), "-o", str(out), "--resume", "--no-progress"])
    assert res.exit_code == 0 and res.stderr == ""


def test_demo_reuses_a_campaign_only_of_the_asked_sample_count(tmp_path):
    import json

    from bayesval.campaign import load_study
    from bayesval.cli.demo import _same_campaign

    folder = tmp_path / "campaign"
    folder.mkdir()
    manifest = {"fingerprint": load_study(None).fingerprint(), "n_samples": 50}
    (folder / "manifest.json").write_text(json.dumps(manifest))
    assert _same_campaign(folder) is True and _same_campaign(folder, 50) is True
    assert _same_campaign(folder, 1000) is False  # moved aside, not resumed with the wrong count
    assert not folder.exists() and len(list(tmp_path.glob("campaign.stale-*"))) == 1
