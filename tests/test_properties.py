"""Property-based tests (Hypothesis) of the boundary: random bad values for the fields of a study
file and for the options of every command end in a clean error — a :class:`ParameterError` from the
loader, one ``error:`` line and exit code 2 from the command line — never a traceback, an internal
error, a hang or a signal; random valid studies run.

The examples are derandomized (the same in every run, so CI never flakes) and few enough that the
suite stays within a minute; ``HYPOTHESIS_PROFILE=explore`` draws fresh, more numerous ones.
"""

from __future__ import annotations

import copy
import json
import math
import os
import string
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from bayesval.campaign import load_campaign, loads_study
from bayesval.campaign.runner import check_study
from bayesval.cli import app
from bayesval.errors import ParameterError
from bayesval.manoeuvres import MANOEUVRES
from bayesval.metrics import METRIC_KEYS

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_campaign_run import study_text  # noqa: E402

_COMMON = dict(deadline=None, database=None, print_blob=True,
               suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                      HealthCheck.data_too_large, HealthCheck.filter_too_much])
settings.register_profile("ci", derandomize=True, **_COMMON)
settings.register_profile("explore", derandomize=False, **_COMMON)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
#: examples per property in the explore profile, relative to the ci profile
SCALE = 10 if os.environ.get("HYPOTHESIS_PROFILE") == "explore" else 1


def examples(n: int) -> settings:
    return settings(max_examples=n * SCALE)


runner = CliRunner()


# --------------------------------------------------------------------------------- TOML writing
def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def to_toml(doc: dict) -> str:
    """A TOML document: scalars and inline tables first, then ``[tables]`` and ``[[arrays]]``."""
    out: list[str] = []

    def table(d: dict, prefix: str) -> None:
        subtables = {k: v for k, v in d.items() if isinstance(v, dict) and v and
                     all(isinstance(x, dict) for x in v.values())}
        arrays = {k: v for k, v in d.items()
                  if isinstance(v, list) and v and all(isinstance(x, dict) for x in v)}
        for k, v in d.items():
            if k not in subtables and k not in arrays:
                out.append(f"{json.dumps(k)} = {toml_value(v)}")
        for k, v in subtables.items():
            name = f"{prefix}{json.dumps(k)}"
            out.append(f"[{name}]")
            table(v, name + ".")
        for k, v in arrays.items():
            for item in v:
                out.append(f"[[{prefix}{json.dumps(k)}]]")
                flat = {kk: vv for kk, vv in item.items()}
                for kk, vv in flat.items():
                    out.append(f"{json.dumps(kk)} = {toml_value(vv)}")

    table(doc, "")
    return "\n".join(out) + "\n"


BASE_TEXT = study_text(samples=3)
BASE = tomllib.loads(BASE_TEXT)


def test_the_toml_writer_round_trips_the_base_study():
    assert tomllib.loads(to_toml(BASE)) == BASE
    assert loads_study(to_toml(BASE)).fingerprint() == loads_study(BASE_TEXT).fingerprint()


# ----------------------------------------------------------------------------- study mutations
#: every field of the study file (those the base study leaves out too), as paths into the document
FIELDS: list[tuple] = [
    ("name",), ("description",), ("samples",), ("seed",), ("dt",), ("chunk_size",),
    ("vehicle",), ("vehicle", "m1"), ("vehicle", "Ccy11"), ("vehicle", "l23"),
    ("reference",), ("reference", "model"), ("reference", "params"), ("reference", "params", "Ccy12"),
    ("manoeuvre",), ("manoeuvre", "name"), ("manoeuvre", "amplitude"), ("manoeuvre", "t0"),
    ("manoeuvre", "t3"), ("manoeuvre", "duration"), ("manoeuvre", "speed"), ("manoeuvre", "t_step"),
    ("test_cases",), ("test_cases", 0), ("test_cases", 0, "name"), ("test_cases", 1, "overrides"),
    ("test_cases", 1, "overrides", "Ccy11"), ("test_cases", 0, "description"),
    ("uncertain",), ("uncertain", "payload_fraction"), ("uncertain", "payload_fraction", "distribution"),
    ("uncertain", "payload_fraction", "args"), ("uncertain", "payload_fraction", "loc"),
    ("uncertain", "payload_fraction", "scale"), ("uncertain", "Ccy12"),
    ("metrics",), ("metrics", "peak_yaw_rate_tractor"), ("metrics", "peak_yaw_rate_tractor", "epsilon"),
    ("metrics", "rearward_amplification", "functional"),
    ("differences",), ("differences", "zero_tolerance"), ("differences", "on_zero"),
    ("timeseries",), ("timeseries", "samples"), ("timeseries", "spread"), ("timeseries", "nominal"),
    ("timeseries", "nominal", "payload_fraction"),
    ("analysis",), ("analysis", "functional"), ("analysis", "coverage"), ("analysis", "family"),
    ("analysis", "rule"), ("analysis", "priors"), ("analysis", "top_families"),
]

NASTY_FLOATS = [0.0, -0.0, -1.0, 1e-300, -1e-300, 1e300, -1e300, 1e9, 0.5, 1.0, 2.0, 17.0,
                math.nan, math.inf, -math.inf]
words = st.text(alphabet=string.ascii_letters + string.digits + "_-.:/ ", max_size=12)
scalars = st.one_of(
    st.booleans(),
    st.integers(min_value=-2**63, max_value=2**63 - 1),
    st.sampled_from([0, -1, 1, 2, 3, 10**6, 10**12]),
    st.floats(),
    st.sampled_from(NASTY_FLOATS),
    st.text(max_size=12),
    words,
    st.sampled_from(["uniform", "norm", "beta", "builtin", "step-steer", "constant-steer",
                     "ninety-degree-turn", "absolute", "error", "auto", "all", "none", "coverage",
                     "quantile:2", "quantile:0.9", "thesis", "x:Y", "os:path"]),
)
values = st.one_of(
    scalars,
    st.lists(scalars, max_size=3),
    st.dictionaries(st.sampled_from(["epsilon", "name", "Ccy11", "m1", "x", "payload_fraction", "loc"]),
                    scalars, max_size=2),
)


def _parent(doc, path):
    for part in path[:-1]:
        if isinstance(doc, dict):
            doc = doc.setdefault(part, {})
        elif isinstance(doc, list) and isinstance(part, int) and part < len(doc):
            doc = doc[part]
        else:
            return None
    return doc


@st.composite
def mutated_studies(draw) -> dict:
    """The base study with one to three fields set to random values, deleted, or given unknown keys."""
    doc = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(FIELDS))
        parent = _parent(doc, path)
        if parent is None:
            continue
        key = path[-1]
        action = draw(st.sampled_from(["set", "set", "set", "delete", "unknown"]))
        if isinstance(parent, list):
            if not isinstance(key, int) or key >= len(parent):
                continue
            if action == "delete":
                del parent[key]
            else:
                parent[key] = draw(values)
        elif not isinstance(parent, dict):
            continue
        elif action == "delete":
            parent.pop(key, None)
        elif action == "unknown":
            parent[draw(st.text(alphabet=string.ascii_lowercase, min_size=1, max_size=8))] = draw(scalars)
        else:
            parent[key] = draw(values)
    return doc


def loaded_or_refused(text: str):
    """The study of ``text``, or ``None`` when it is refused with a ParameterError (nothing else)."""
    try:
        study = loads_study(text, source="study.toml")
        check_study(study)
        study.fingerprint()
        return study
    except ParameterError as exc:
        assert exc.field and exc.reason, repr(exc)  # it names the key and what is wrong
        return None


@examples(300)
@given(mutated_studies())
def test_the_loader_refuses_bad_fields_with_a_parameter_error_only(doc):
    loaded_or_refused(to_toml(doc))


@examples(25)
@given(mutated_studies())
def test_a_campaign_of_a_study_with_bad_fields_ends_cleanly(tmp_path_factory, doc):
    text = to_toml(doc)
    folder = tmp_path_factory.mktemp("mutated")
    (folder / "s.toml").write_text(text, encoding="utf-8")
    res = runner.invoke(app, ["campaign", str(folder / "s.toml"), "--out", str(folder / "out"),
                              "--samples", "2", "--no-progress"])
    assert_clean(res)
    event(f"exit code {res.exit_code}")
    if loaded_or_refused(text) is None:
        assert res.exit_code == 2


@examples(60)
@given(st.text(max_size=200))
def test_the_loader_refuses_random_text_with_a_parameter_error_only(text):
    loaded_or_refused(text)


# --------------------------------------------------------------------------------- the CLI
def assert_clean(res, allow_success: bool = True) -> None:
    """Exit code 0 (if allowed) or 2, never a traceback or an internal error; a user error is one
    ``error:`` line (click's usage errors have their own box)."""
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    assert "Traceback" not in res.output and "internal error" not in res.output, res.output
    assert res.exit_code in ((0, 2) if allow_success else (2,)), (res.exit_code, res.output)
    if res.exit_code == 2 and "Usage:" not in res.stderr:
        lines = res.stderr.splitlines()
        assert lines and lines[-1].startswith("error: ") and all(
            line.startswith("campaign: ") for line in lines[:-1]), res.stderr


def opt(name: str, value) -> list[str]:
    return [] if value is None else [name, str(value)]


floats_text = st.one_of(st.floats().map(repr), st.sampled_from(NASTY_FLOATS).map(repr), words)
assignments = st.one_of(
    st.tuples(st.sampled_from(["Ccy11", "m1", "l23", "Izz2", "mu_road", "x", ""]), floats_text)
    .map(lambda t: f"{t[0]}={t[1]}"),
    words,
)


@examples(25)
@given(model=st.sampled_from(["reference", "abstract", "bicycle"]),
       manoeuvre=st.one_of(st.none(), st.sampled_from([*MANOEUVRES, "slalom"])),
       steer=st.one_of(st.none(), st.sampled_from([0.0, 0.05, -0.3, 3.0, 1e9, math.nan, math.inf])),
       speed=st.one_of(st.none(), st.sampled_from([0.0, -10.0, 1e-6, 30.0, 200.0, 1e9, math.nan])),
       duration=st.one_of(st.none(), st.sampled_from([0.0, -1.0, 0.001, 0.05, 3.0, 1e7, math.inf])),
       dt=st.one_of(st.none(), st.sampled_from([0.0, -0.01, 1e-9, 0.01, 0.05, 0.3, 7.0, math.nan])),
       payload=st.one_of(st.none(), st.sampled_from([0.0, 0.5, 1.0, -0.1, 1.5, math.nan])),
       sets=st.lists(assignments, max_size=2))
def test_simulate_with_random_options_is_clean(tmp_path_factory, model, manoeuvre, steer, speed, duration,
                                               dt, payload, sets):
    out = tmp_path_factory.mktemp("sim") / "run.csv"
    args = ["simulate", "--model", model, "--out", str(out), *opt("--manoeuvre", manoeuvre),
            *opt("--steer-rad", steer), *opt("--speed-kmh", speed), *opt("--duration", duration),
            *opt("--dt", dt), *opt("--payload", payload)]
    for s in sets:
        args += ["--set", s]
    res = runner.invoke(app, args)
    assert_clean(res)
    if res.exit_code == 0:  # what was written reads back
        assert_clean(runner.invoke(app, ["metrics", str(out)]))


@examples(15)
@given(payload=st.one_of(st.none(), st.sampled_from([0.0, 0.25, 2.0, -1.0, math.nan, math.inf])),
       sets=st.lists(assignments, max_size=2))
def test_compare_with_random_options_is_clean(payload, sets):
    args = ["compare", *opt("--payload", payload)]
    for s in sets:
        args += ["--set", s]
    assert_clean(runner.invoke(app, args))


@pytest.fixture(scope="module")
def run_csv(tmp_path_factory) -> str:
    out = tmp_path_factory.mktemp("runcsv") / "run.csv"
    res = runner.invoke(app, ["simulate", "--model", "abstract", "--out", str(out),
                              "--manoeuvre", "step-steer", "--duration", "2"])
    assert res.exit_code == 0, res.output
    return out.read_text()


#: edits of a run CSV: (what, where, value); where is taken modulo the lines or cells there are
csv_edits = st.lists(st.tuples(st.sampled_from(["drop", "cell", "line", "truncate", "header", "units"]),
                               st.integers(0, 10**6),
                               st.one_of(floats_text, st.just(""), st.text(max_size=30)),
                               st.lists(words, max_size=20)), min_size=1, max_size=3)


def corrupt(text: str, edits) -> str:
    lines = text.splitlines()
    for kind, where, value, units in edits:
        i = where % max(len(lines), 1)
        if kind == "drop" and lines:
            del lines[i]
        elif kind == "cell" and lines:
            cells = lines[i].split(",")
            cells[where % len(cells)] = value
            lines[i] = ",".join(cells)
        elif kind == "line" and lines:
            lines[i] = value
        elif kind == "truncate":
            lines = lines[: where % (len(lines) + 1)]
        elif kind == "header":
            k = next((j for j, line in enumerate(lines) if not line.startswith("#")), None)
            if k is not None:
                cols = lines[k].split(",")
                cols[where % len(cols)] = value
                lines[k] = ",".join(cols)
        elif kind == "units":
            lines.insert(0, "# units: " + ",".join(units))
    return "\n".join(lines) + "\n"


@examples(40)
@given(edits=csv_edits)
def test_metrics_of_a_corrupted_run_csv_is_clean(run_csv, tmp_path_factory, edits):
    path = tmp_path_factory.mktemp("bad") / "run.csv"
    path.write_text(corrupt(run_csv, edits), encoding="utf-8")
    assert_clean(runner.invoke(app, ["metrics", str(path), "--json", str(path.with_suffix(".json"))]))


observations = st.lists(st.one_of(st.floats(min_value=-1.0, max_value=2.0), st.sampled_from(NASTY_FLOATS),
                                  words), min_size=0, max_size=40)


def data_file(folder: Path, column: list, name: str = "d") -> Path:
    path = folder / "data.csv"
    path.write_text(name + "\n" + "".join(f"{v}\n" for v in column), encoding="utf-8")
    return path


@examples(15)
@given(values=observations, column=st.sampled_from(["d", "x", ""]),
       rank=st.sampled_from(["sse", "aic", "bic", "ks", "r2"]),
       families=st.one_of(st.none(),
                          st.sampled_from(["beta", "norm,beta", "gamma", "nope", ",", "beta,beta"])),
       bins=st.sampled_from([-1, 0, 4, 5, 20, 10**6]), budget=st.sampled_from([-1.0, 0.0, 1e-9, 2.0]))
def test_fit_with_random_data_and_options_is_clean(tmp_path_factory, values, column, rank, families, bins,
                                                   budget):
    path = data_file(tmp_path_factory.mktemp("fit"), values)
    args = ["fit", str(path), "--column", column, "--rank", rank, "--bins", str(bins),
            "--time-budget", str(budget), *opt("--families", families if families is not None else "beta")]
    assert_clean(runner.invoke(app, args))


#: relative differences in (0, 1), values outside a family's support (0, 1, > 1, < 0) and values no
#: reader takes
differences = st.lists(st.one_of(st.floats(min_value=1e-6, max_value=1 - 1e-6), st.sampled_from(
    [0.0, 1.0, 1.5, -0.2, math.nan, math.inf, -math.inf]), words), min_size=0, max_size=40)


@examples(10)
@given(values=differences, family=st.sampled_from(["beta", "norm", "nope", "gamma"]),
       eps=st.sampled_from([-0.1, 0.0, 0.06, 1.0, 5.0, math.nan, math.inf]),
       prior=st.sampled_from([0.5, 0.0, 1.0, -1.0, 2.0, math.nan]),
       threshold=st.sampled_from([0.9, 0.0, 1.0, 1.5, math.nan]),
       method=st.one_of(st.none(), st.sampled_from(["default", "model-index", "bridge"])))
def test_test_with_random_data_and_options_is_clean(tmp_path_factory, values, family, eps, prior, threshold,
                                                    method):
    path = data_file(tmp_path_factory.mktemp("test"), values)
    args = ["test", str(path), "--family", family, "--eps", str(eps), "--prior-h0", str(prior),
            "--threshold", str(threshold), "--seed", "1", *opt("--mc-method", method)]
    assert_clean(runner.invoke(app, args))


@examples(20)
@given(samples=st.one_of(st.none(), st.sampled_from([-1, 0, 2, "x"])),
       chunk=st.one_of(st.none(), st.sampled_from([-5, 0, 1, 2, 10**9])),
       workers=st.one_of(st.none(), st.sampled_from([-1, 0, "two"])),
       scheduler=st.one_of(st.none(), st.sampled_from(["localhost", "", "udp://x", "tcp//x"])),
       resume=st.booleans(), threads=st.booleans())
def test_campaign_with_random_options_is_clean(tmp_path_factory, samples, chunk, workers, scheduler, resume,
                                               threads):
    folder = tmp_path_factory.mktemp("camp")
    study = folder / "s.toml"
    study.write_text(BASE_TEXT)
    args = ["campaign", str(study), "--out", str(folder / "out"), "--no-progress", *opt("--samples", samples),
            *opt("--chunk-size", chunk), *opt("--workers", workers), *opt("--scheduler", scheduler),
            *(["--resume"] if resume else []), *(["--threads"] if threads else [])]
    res = runner.invoke(app, args)
    assert_clean(res)
    if res.exit_code == 0:
        assert load_campaign(folder / "out").sizes["sample"] == (samples or 3)


@examples(20)
@given(draws=st.one_of(st.none(), st.sampled_from([-1, 0, 49, 100])),
       tune=st.one_of(st.none(), st.sampled_from([-1, 10, 100])),
       jobs=st.one_of(st.none(), st.sampled_from([-3, -1, 1])),
       select=st.sampled_from(["ppc", "rank", "best", ""]),
       method=st.one_of(st.none(), st.sampled_from(["default", "bridge", "MODEL-INDEX"])),
       samples=st.one_of(st.none(), st.sampled_from([-1, 0, 2])), out_is_file=st.booleans())
def test_run_and_demo_refuse_bad_options_before_computing(tmp_path_factory, draws, tune, jobs, select, method,
                                                          samples, out_is_file):
    bad = [draws is not None and draws < 50, tune is not None and tune < 50, jobs is not None and jobs < 0,
           select not in ("ppc", "rank"), method not in (None, "default"),
           samples is not None and samples <= 0, out_is_file]
    assume(any(bad))  # a run with good options would compute a whole study
    folder = tmp_path_factory.mktemp("run")
    study = folder / "s.toml"
    study.write_text(BASE_TEXT)
    out = folder / "out"
    if out_is_file:
        out.write_text("a file\n")
    common = [*opt("--samples", samples), *opt("-j", jobs), "--select-likelihood", select, "--no-progress"]
    res = runner.invoke(app, ["run", str(study), "--out", str(out), *common, *opt("--draws", draws),
                              *opt("--tune", tune), *opt("--mc-method", method)])
    assert_clean(res, allow_success=False)
    if any(bad[2:4]) or bad[6] or (samples is not None and samples <= 0):  # options demo has too
        res = runner.invoke(app, ["demo", "--out", str(out), *common])
        assert_clean(res, allow_success=False)
    assert not (out.is_dir() and (out / "results.json").exists())


# ------------------------------------------------------------------- random valid studies run
@st.composite
def valid_studies(draw) -> dict:
    """Small studies within every documented range: short manoeuvres, few samples."""
    name = draw(st.sampled_from(["ninety-degree-turn", "constant-steer", "step-steer"]))
    dt = draw(st.sampled_from([0.01, 0.02, 0.05]))
    if name == "ninety-degree-turn":
        man = {"name": name, "t0": 0.5, "t1": 1.5, "t2": 2.5, "t3": 3.5, "duration": 4.0,
               "amplitude": draw(st.floats(-0.1, 0.1).filter(lambda a: abs(a) > 0.01))}
    elif name == "constant-steer":
        man = {"name": name, "t_start": draw(st.sampled_from([0.0, 0.5])), "ramp": 1.0, "duration": 4.0,
               "amplitude": draw(st.floats(0.01, 0.1))}
    else:
        man = {"name": name, "t_step": 0.5, "rise": draw(st.sampled_from([0.1, 0.2])), "duration": 3.0,
               "amplitude": draw(st.floats(-0.08, -0.01) | st.floats(0.01, 0.08))}
    man["speed"] = draw(st.floats(5.0, 20.0))
    metrics = draw(st.lists(st.sampled_from(["peak_yaw_rate_tractor", "peak_yaw_rate_trailer",
                                             "peak_lat_acc_tractor", "peak_lat_acc_trailer",
                                             "rearward_amplification"]), min_size=1, max_size=3, unique=True))
    n_cases = draw(st.integers(1, 2))
    loc = draw(st.floats(0.0, 0.5))
    return {
        "name": "random-study", "seed": draw(st.integers(0, 2**32)), "samples": draw(st.integers(1, 3)),
        "chunk_size": draw(st.integers(1, 3)), "dt": dt,
        "reference": {"model": BASE["reference"]["model"]},
        "manoeuvre": man,
        "test_cases": [{"name": f"TC{i + 1}", "overrides": {"Ccy11": draw(st.floats(2.0, 12.0))}}
                       for i in range(n_cases)],
        "uncertain": {"payload_fraction": {"distribution": "uniform", "loc": loc,
                                           "scale": draw(st.floats(0.01, 1.0 - loc))}},
        "metrics": {k: {"epsilon": draw(st.floats(0.01, 1.0))} for k in metrics},
        "differences": {"on_zero": "absolute"},
        "timeseries": {"spread": draw(st.integers(0, 2))},
    }


@examples(6)
@given(doc=valid_studies())
def test_random_valid_studies_run(tmp_path_factory, doc):
    folder = tmp_path_factory.mktemp("valid")
    study = folder / "s.toml"
    study.write_text(to_toml(doc))
    res = runner.invoke(app, ["campaign", str(study), "--out", str(folder / "out"), "--no-progress"])
    assert res.exit_code == 0, res.output
    ds = load_campaign(folder / "out")
    assert ds.sizes == {"sample": doc["samples"], "test_case": len(doc["test_cases"]),
                        "metric": len(doc["metrics"])}
    assert set(ds["metric"].values) <= set(METRIC_KEYS)
    d = ds["d"].values
    assert np.all(np.isnan(d) | (d >= 0))  # Eq. 4.1: a relative difference is never negative

