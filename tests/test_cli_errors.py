"""The command line's edges: every command turns bad input into one line ``error: …`` on stderr with
exit code 2 and no traceback, output paths are checked before anything is computed, and the options
that mean the same thing have the same names on every command."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from bayesval.cli import app
from bayesval.cli.errors import describe, user_errors
from bayesval.errors import ParameterError

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_campaign_run import study_text  # noqa: E402

runner = CliRunner()


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    """A study file, a data CSV, a plain file (to put a folder 'under') and a missing folder."""
    tmp = tmp_path_factory.mktemp("cli")
    study = tmp / "s.toml"
    study.write_text(study_text(samples=4))
    data = tmp / "d.csv"
    data.write_text("d\n" + "".join(f"{0.01 + 0.001 * i}\n" for i in range(40)))
    plain = tmp / "plain.txt"
    plain.write_text("not a folder\n")
    return {"tmp": tmp, "study": study, "data": data, "plain": plain, "missing": tmp / "no-such-folder"}


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def assert_user_error(res, *needles: str) -> None:
    """Exit code 2, one line on stderr starting ``error:`` naming ``needles``, nothing on stdout."""
    assert res.exit_code == 2, (res.exit_code, res.output)
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    assert "Traceback" not in res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)
    assert res.stdout == ""  # no table, no "wrote …": nothing that looks like success


#: per command: (arguments, words the error line must contain); paths filled in from ``files``
BAD_VALUES = {
    "calibrate": [
        (["{study}", "--out", "{tmp}/k1", "--params", "Ccy11,Cyy12"],
         ["--params", "Cyy12", "not a parameter"]),
        (["{study}", "--out", "{tmp}/k2", "--manoeuvres", "slalom"],
         ["--manoeuvres", "slalom", "step-steer"]),
        (["{study}", "--out", "{tmp}/k3", "--samples", "0"], ["--samples", "0"]),
        (["{study}", "--out", "{plain}/k"], ["--out", "plain.txt", "not a folder"]),
    ],
    "campaign": [
        (["{study}", "--out", "{tmp}/c1", "--chunk-size", "0"], ["chunk_size", "0"]),
        (["{study}", "--out", "{plain}/c", "--no-progress"], ["--out", "plain.txt", "not a folder"]),
        (["{study}", "--out", "{tmp}/c2", "--scheduler", "localhost"], ["scheduler", "localhost"]),
    ],
    "compare": [(["--payload", "2"], ["payload", "2.0", "[0, 1]"])],
    "demo": [
        (["--out", "{tmp}/demo", "--select-likelihood", "best"], ["select", "best"]),
        (["--out", "{plain}/demo"], ["--out", "plain.txt"]),
        (["--out", "{tmp}/demo", "-j", "-1"], ["workers", "-1", "--analysis-workers"]),
    ],
    "export-fmu": [
        (["--model", "bicycle", "--out", "{tmp}/a.fmu"], ["--model", "bicycle", "reference", "abstract"]),
        (["--fmi-version", "1", "--out", "{tmp}/a.fmu"], ["--fmi-version", "1", "[2, 3]"]),
        (["--model-exchange", "--out", "{tmp}/a.fmu"], ["--model-exchange", "--fmi-version 3"]),
        (["--out", "{tmp}/truck.zip"], ["--out", "truck.zip", ".fmu"]),
        (["--out", "{missing}/truck.fmu"], ["--out", "no-such-folder", "does not exist"]),
    ],
    "fit": [
        (["{data}", "--rank", "r2"], ["--rank", "r2"]),
        (["{data}", "--json", "{missing}/rank.json"], ["--json", "no-such-folder", "does not exist"]),
        (["{tmp}/none.csv"], ["none.csv", "not found"]),
    ],
    "manoeuvres": [
        (["slalom"], ["NAME", "slalom", "unknown manoeuvre"]),
    ],
    "metrics": [
        (["{tmp}/missing-run.csv"], ["missing-run.csv"]),
        (["{tmp}/missing-run.csv", "--json", "{missing}/m.json"], ["--json", "no-such-folder"]),
    ],
    "run": [
        (["{study}", "--out", "{tmp}/r1", "--mc-method", "bridge"], ["--mc-method", "bridge", "model-index"]),
        (["{study}", "--out", "{tmp}/r2", "--samples", "0", "--no-progress"], ["samples", "0"]),
        (["{study}", "--out", "{plain}/r"], ["--out", "plain.txt"]),
    ],
    "sensitivity": [
        (["{study}", "--out", "{tmp}/s1", "--method", "fast"], ["method", "fast", "sobol"]),
        (["{study}", "--out", "{tmp}/s2", "--samples", "100"], ["samples", "100", "power of 2"]),
        (["{study}", "--out", "{plain}/s"], ["--out", "plain.txt", "not a folder"]),
    ],
    "simulate": [
        (["--model", "bicycle", "--out", "{tmp}/x.csv"], ["--model", "bicycle"]),
        (["--model", "abstract", "--out", "{missing}/run.csv"],
         ["--out", "no-such-folder", "does not exist"]),
        (["--model", "abstract", "--out", "{tmp}"], ["--out", "is a folder"]),
        (["--model", "abstract", "--manoeuvre", "pulse-steer", "--param", "width=0", "--out", "{tmp}/p.csv"],
         ["width", "0"]),
    ],
    "test": [
        (["{data}", "--family", "beta", "--eps", "0.06", "--mc-method", "bridge"], ["--mc-method", "bridge"]),
        (["{data}", "--family", "beta", "--eps", "0.06", "--method", "bridge"], ["--method", "bridge"]),
        (["{data}", "--family", "beta", "--eps", "0.06", "--json", "{missing}/t.json"], ["--json"]),
        (["{data}", "--family", "beta", "--eps", "0.06", "--method", "default", "--mc-method", "model-index"],
         ["--method", "old name of --mc-method"]),
    ],
}


def test_every_command_has_bad_input_cases():
    assert set(BAD_VALUES) == {c.name for c in app.registered_commands}


@pytest.mark.parametrize(("command", "args", "needles"),
                         [(c, a, n) for c, cases in BAD_VALUES.items() for a, n in cases])
def test_bad_input_is_one_error_line_on_stderr(files, command, args, needles):
    res = invoke(command, *(a.format(**files) for a in args))
    assert_user_error(res, *needles)


def test_nothing_is_computed_before_an_output_path_is_refused(files):
    out = files["tmp"] / "never"
    res = invoke("campaign", files["study"], "--out", out, "--chunk-size", "0")
    assert res.exit_code == 2 and not (out / "manifest.json").exists()
    res = invoke("demo", "--out", out, "--select-likelihood", "best")
    assert res.exit_code == 2 and not (out / "campaign").exists()


@pytest.mark.parametrize("args", [["campaign", "--out", "o", "--samples", "abc"],
                                  ["fit"], ["test", "d.csv", "--eps", "x"], ["run", "missing-study.toml"]])
def test_usage_errors_stay_clicks_with_exit_code_2(args):
    res = invoke(*args)
    assert res.exit_code == 2 and "Traceback" not in res.output and res.stdout == ""


def test_markup_in_a_message_is_printed_as_is():
    res = invoke("compare", "--set", "[red]Ccy11=1")
    assert_user_error(res, "[red]Ccy11")


def test_os_errors_are_one_line_naming_the_path(capsys):
    @user_errors
    def write():
        raise FileNotFoundError(2, "No such file or directory", "/x/[b]y.json")

    with pytest.raises(typer.Exit) as info:
        write()
    assert info.value.exit_code == 2
    err = capsys.readouterr().err
    assert err == "error: /x/[b]y.json: No such file or directory\n"
    assert describe(ParameterError("f", 1, "line one\nline two")) == "f = 1: line one; line two"


def test_the_old_method_option_is_hidden_but_works(files):
    help_text = invoke("test", "--help").output
    assert "--mc-method" in help_text and "--method " not in help_text
    res = invoke("test", files["data"], "--family", "beta", "--eps", "0.06", "--method", "default",
                 "--seed", "1")
    assert res.exit_code == 0, res.output
    assert "(default)" in res.stdout and res.stderr == ""


def test_fit_writes_json_before_printing(files):
    out = files["tmp"] / "rank.json"
    res = invoke("fit", files["data"], "--families", "beta,norm", "--json", out)  # --column d by default
    assert res.exit_code == 0, res.output
    assert out.exists() and "beta" in res.stdout


def _options_by_long_name() -> dict[str, dict[str, set[str]]]:
    group = typer.main.get_command(app)
    seen: dict[str, dict[str, set[str]]] = {}
    for name, cmd in group.commands.items():
        for p in cmd.params:
            if isinstance(p, typer.core.TyperOption) and not p.hidden:
                long = next(o for o in p.opts if o.startswith("--"))
                seen.setdefault(long, {})[name] = set(p.opts) | set(p.secondary_opts)
    return seen


def test_the_same_option_has_the_same_flags_on_every_command():
    seen = _options_by_long_name()
    for long, per_command in seen.items():
        assert len({frozenset(v) for v in per_command.values()}) == 1, (long, per_command)
    shorts = {"--out": "-o", "--samples": "-n", "--workers": "-w", "--column": "-c",
              "--analysis-workers": "-j"}
    for long, short in shorts.items():
        assert all(short in v for v in seen[long].values()), long
    assert set(seen["--out"]) == {"calibrate", "campaign", "demo", "export-fmu", "run", "sensitivity",
                                  "simulate"}
    assert set(seen["--mc-method"]) == {"run", "test"}
    assert set(seen["--column"]) == {"fit", "test"}
    assert set(seen["--json"]) == {"fit", "metrics", "test"}


def test_errors_survive_a_trip_to_a_worker_process():
    import pickle

    from bayesval.campaign.config import StudyConfigError
    from bayesval.errors import ParameterError

    for err in (ParameterError("m1", -1.0, "must be > 0", "study.toml"),
                StudyConfigError("metrics.x.epsilon", 2.0, "must be <= 1", "study.toml", 7)):
        back = pickle.loads(pickle.dumps(err))
        assert type(back) is type(err) and str(back) == str(err) and back.source == err.source


def _internal_error(res, log_dir: Path) -> str:
    """Exit code 1, one line naming the exception and a log file in ``log_dir`` with the traceback."""
    assert res.exit_code == 1, (res.exit_code, res.output)
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: internal error (ZeroDivisionError: "), res.stderr
    assert "Traceback" not in res.output and res.stdout == ""
    logs = list(log_dir.glob("bayesval-error-*.log"))
    assert len(logs) == 1 and str(logs[0]) in lines[0]
    text = logs[0].read_text()
    assert "Traceback (most recent call last)" in text and "ZeroDivisionError: a bug" in text
    assert "bayesval 0." in text and "command: " in text
    return lines[0]


def test_an_internal_error_is_one_line_pointing_to_a_log_in_the_output_folder(files, monkeypatch):
    import bayesval.campaign

    def broken(*args, **kwargs):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(bayesval.campaign, "run_campaign", broken)
    out = files["tmp"] / "internal"
    out.mkdir()
    _internal_error(invoke("campaign", files["study"], "--out", out, "--no-progress"), out)


def test_an_internal_error_without_an_output_folder_logs_to_the_temporary_folder(files, monkeypatch,
                                                                                tmp_path):
    import tempfile

    import bayesval.likelihood.data

    def broken(*args, **kwargs):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(bayesval.likelihood.data, "read_column", broken)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    _internal_error(invoke("fit", files["data"]), tmp_path)


def test_notes_added_on_the_way_follow_on_the_same_line():
    err = ParameterError("f", 1, "bad")
    err.add_note("2 of 3 chunks are stored in out")
    assert describe(err) == "f = 1: bad; 2 of 3 chunks are stored in out"
