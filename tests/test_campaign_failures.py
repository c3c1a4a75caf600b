"""A campaign whose study draws values a model refuses: the error names the study file, the key, its
line and the values; a campaign that fails before its first chunk leaves the folder as it was; one
that fails later keeps its chunks and says how to go on; a folder of another study says what to do."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from bayesval.campaign import load_campaign, loads_study, run_campaign
from bayesval.campaign.config import DistributionSpec
from bayesval.campaign.sampling import draw_samples
from bayesval.campaign.storage import CampaignStore, Layout, chunk_path
from bayesval.cli import app
from bayesval.errors import ParameterError

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_campaign_run import study_text  # noqa: E402

UNIFORM = '[uncertain.payload_fraction]\ndistribution = "uniform"\n'
SEED = 1234  # study_text's


def with_payload(text: str, spec: str) -> str:
    """``study_text`` with the payload distribution's table body replaced by ``spec``."""
    assert UNIFORM in text
    return text.replace(UNIFORM, f"[uncertain.payload_fraction]\n{spec}\n")


def line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if line.startswith(needle))


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def error_line(res) -> str:
    """The one ``error:`` line of a failed command (exit code 2, no traceback, nothing on stdout)."""
    assert res.exit_code == 2, res.output
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    assert "Traceback" not in res.output and res.stdout == ""
    return lines[0]


def test_a_payload_outside_0_1_names_file_key_line_and_values_and_leaves_nothing(tmp_path):
    text = with_payload(study_text(samples=8), 'distribution = "uniform"\nloc = 0.5\nscale = 1')
    study = tmp_path / "study.toml"
    study.write_text(text)
    # the first sample the reference refuses, computed here from the documented streams
    drawn = draw_samples({"payload_fraction": DistributionSpec(distribution="uniform", loc=0.5, scale=1.0)},
                         np.arange(8), SEED)["payload_fraction"]
    first = int(np.flatnonzero(drawn > 1)[0])
    out = tmp_path / "out"
    line = error_line(invoke("campaign", study, "--out", out, "--no-progress"))
    for needle in (f"uncertain.payload_fraction = 'uniform(loc=0.5, scale=1)' (in {study}, line "
                   f"{line_of(text, '[uncertain.payload_fraction]')})",
                   f"the reference model refuses sample {first} = {drawn[first]:.6g}: must lie in [0, 1]",
                   "this distribution draws values in [0.5, 1.5]", "nothing was stored"):
        assert needle in line, (needle, line)
    assert not out.exists()  # as it was: not there
    kept = tmp_path / "kept"
    kept.mkdir()
    (kept / "notes.txt").write_text("mine\n")
    error_line(invoke("campaign", study, "--out", kept, "--no-progress"))
    assert sorted(p.name for p in kept.iterdir()) == ["notes.txt"]  # as it was: the user's file only
    # the study fixed, the same folder takes the campaign without --resume
    study.write_text(study_text(samples=8))
    res = invoke("campaign", study, "--out", kept, "--no-progress")
    assert res.exit_code == 0, res.output
    assert load_campaign(kept).sizes["sample"] == 8


def test_a_nominal_value_the_model_refuses_names_its_key(tmp_path):
    text = study_text(samples=4).replace("nominal = { payload_fraction = 0.0 }",
                                         "nominal = { payload_fraction = 2.0 }")
    with pytest.raises(ParameterError) as info:
        run_campaign(loads_study(text, source="s.toml"), tmp_path / "o", workers=0, progress=False)
    assert info.value.field == "timeseries.nominal.payload_fraction" and info.value.value == 2.0
    assert info.value.source == f"s.toml, line {line_of(text, 'nominal =')}"
    assert "refuses the nominal run's value: must lie in [0, 1]" in str(info.value)
    assert not (tmp_path / "o").exists()


def test_an_abstract_model_parameter_the_model_refuses_names_its_key(tmp_path):
    for loc, what in ((0.5, "sample"), (0.0, "the nominal run's value (the median)")):
        text = study_text(samples=8) + f'[uncertain.Ccy12]\ndistribution = "norm"\nloc = {loc}\nscale = 1\n'
        with pytest.raises(ParameterError) as info:
            run_campaign(loads_study(text, source="s.toml"), tmp_path / "o", workers=0, progress=False)
        err = info.value
        assert err.field == "uncertain.Ccy12" and err.value == f"norm(loc={loc:g}, scale=1)"
        assert err.source == f"s.toml, line {line_of(text, '[uncertain.Ccy12]')}"
        assert f"the abstract model (TC1) refuses {what}" in err.reason
        assert "must be a finite number > 0" in err.reason and "[-inf, inf]" in err.reason


def _late_failure() -> tuple[str, int, int]:
    """A payload N(0.5, 0.25) and a chunk size whose first chunk draws only values in [0, 1] and whose
    later chunk draws one outside: (distribution lines, chunk size, number of samples)."""
    spec = DistributionSpec(distribution="norm", loc=0.5, scale=0.25)
    drawn = draw_samples({"payload_fraction": spec}, np.arange(400), SEED)["payload_fraction"]
    bad = int(np.flatnonzero((drawn < 0) | (drawn > 1))[0])
    assert bad >= 2
    size = bad // 2 + 1  # chunk 0 clean, the bad sample in chunk 1
    return 'distribution = "norm"\nloc = 0.5\nscale = 0.25', size, 3 * size


def test_a_later_failure_keeps_the_chunks_and_every_refusal_says_what_to_do(tmp_path):
    spec, size, n = _late_failure()
    study = tmp_path / "study.toml"
    study.write_text(with_payload(study_text(samples=n), spec))
    out = tmp_path / "out"
    line = error_line(invoke("campaign", study, "--out", out, "--chunk-size", size, "--no-progress"))
    assert "uncertain.payload_fraction = 'norm(loc=0.5, scale=0.25)'" in line
    assert f"1 of 3 chunks ({size} of {n} samples) are stored in {out}" in line
    assert "--resume finishes them with the same study" in line
    assert f"with a changed study use another --out, or delete {out}" in line
    assert chunk_path(out, 0).exists()
    study.write_text(study_text(samples=n))  # fixed: another study
    line = error_line(invoke("campaign", study, "--out", out, "--no-progress"))
    assert "already holds a campaign" in line and f"use another --out, or delete {out}" in line
    line = error_line(invoke("campaign", study, "--out", out, "--resume", "--no-progress"))
    assert "holds another study" in line and f"use another --out, or delete {out} to start afresh" in line


def test_a_campaign_that_stored_nothing_is_replaced_with_a_warning(tmp_path):
    """As a campaign killed before its first chunk leaves it: a manifest (of another study), no chunk."""
    other = loads_study(study_text(samples=4).replace('name = "test-study"', 'name = "other"'))
    CampaignStore(tmp_path).create(other, Layout(4, 4, ()))
    study = tmp_path / "s.toml"
    study.write_text(study_text(samples=4))
    res = invoke("campaign", study, "--out", tmp_path, "--no-progress")
    assert res.exit_code == 0, res.output
    assert res.stderr == f"campaign: {tmp_path} held a campaign that stored nothing; starting afresh\n"
    assert load_campaign(tmp_path).attrs["study_name"] == "test-study"


def test_a_chunk_too_big_for_the_memory_is_refused_before_anything_runs(tmp_path):
    from bayesval.campaign.execution import MAX_CHUNK_STEPS

    long_turn = study_text(samples=200).replace('name = "ninety-degree-turn"',
                                                'name = "ninety-degree-turn"\nduration = 1000.0')
    text = long_turn.replace("chunk_size = 16", "chunk_size = 100")
    steps = 100_001  # 1000 s at dt = 0.01 s
    assert 100 * steps > MAX_CHUNK_STEPS >= 99 * steps
    with pytest.raises(ParameterError) as info:
        run_campaign(loads_study(text, source="s.toml"), tmp_path / "o", progress=False)
    assert info.value.field == "chunk_size"
    assert info.value.source == f"s.toml, line {line_of(text, 'chunk_size')}"
    assert "at most 99 samples per chunk" in info.value.reason
    with pytest.raises(ParameterError, match="a chunk of 100 samples") as info:
        run_campaign(loads_study(long_turn), tmp_path / "o", progress=False, chunk_size=100)
    assert info.value.source == "--chunk-size"
    assert not (tmp_path / "o").exists()
