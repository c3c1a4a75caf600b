"""Options shared by the commands: the same name, short flag and meaning on every command.

| option | short | meaning |
| --- | --- | --- |
| ``--out`` | ``-o`` | output folder (``campaign``, ``run``, ``demo``) or file (``simulate``) |
| ``--samples`` | ``-n`` | Monte Carlo samples |
| ``--workers`` | ``-w`` | local Dask workers of the campaign |
| ``--scheduler`` | | an existing Dask scheduler |
| ``--resume`` | | finish an interrupted campaign |
| ``--progress/--no-progress`` | | progress bars on stderr |
| ``--analysis-workers`` | ``-j`` | processes for the analyses and figures |
| ``--select-likelihood`` | | how the study picks the likelihood family |
| ``--mc-method`` | | model-comparison method (``run``, ``test``) |
| ``--column`` | ``-c`` | the CSV column of the data (``fit``, ``test``) |
| ``--json`` | | write the results as JSON to this file |
| ``--seed`` | | random seed |
| ``--payload``, ``--set`` | | payload fraction; model parameter overrides (``simulate``, ``compare``) |

Output paths are checked when the command line is read, before anything is computed, so a result
is never computed and then lost to a missing folder.
"""

from __future__ import annotations

import os
import typing
from pathlib import Path
from typing import Annotated

import typer

from bayesval.cli.errors import user_errors
from bayesval.errors import ParameterError

SOURCE = "command line"


# ----- checks ---------------------------------------------------------------------------------
def check_output_file(path: Path | None, option: str) -> Path | None:
    """``path`` can be written as a file: its folder exists and is writable, it is not a folder."""
    if path is None:
        return None
    if path.is_dir():
        raise ParameterError(option, str(path), "is a folder; give a file name", SOURCE)
    folder = path.parent
    if not folder.is_dir():
        raise ParameterError(option, str(path), f"folder {folder} does not exist", SOURCE)
    if not os.access(folder, os.W_OK | os.X_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise ParameterError(option, str(path), "is not writable", SOURCE)
    return path


def check_output_folder(path: Path | None, option: str) -> Path | None:
    """``path`` is a folder or can be created as one (its nearest existing parent is a writable
    folder)."""
    if path is None:
        return None
    existing = next(p for p in (path, *path.parents) if p.exists())
    if not existing.is_dir():
        what = "is a file" if existing == path else f"cannot be created: {existing} is a file"
        raise ParameterError(option, str(path), f"{what}, not a folder", SOURCE)
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ParameterError(option, str(path), f"{existing} is not writable", SOURCE)
    return path


def mc_methods() -> tuple[str, ...]:
    """The model-comparison methods of :func:`bayesval.hypothesis.model_comparison`."""
    from bayesval.hypothesis.model_comparison import Method

    return typing.get_args(Method)


def check_mc_method(method: str | None, option: str = "--mc-method") -> str | None:
    """``method`` is a model-comparison method (``None``: the default)."""
    if method is not None and method not in mc_methods():
        raise ParameterError(option, method, f"must be one of {', '.join(mc_methods())}", SOURCE)
    return method


def check_analysis_workers(workers: int | None, option: str = "--analysis-workers") -> int | None:
    """``workers`` is a process count for :mod:`bayesval.parallel` (checked before the campaign runs,
    which comes before the analyses that use it)."""
    from bayesval.parallel import resolve_workers

    resolve_workers(workers, source=option)
    return workers


def checked_by(check):
    """A typer callback running ``check(value, option name)`` when the command line is read."""

    @user_errors
    def callback(param: typer.CallbackParam, value):
        return check(value, param.opts[0])

    return callback


# ----- options --------------------------------------------------------------------------------
def out_folder(help: str):  # noqa: A002  (typer's name)
    """``--out/-o`` as an output folder (created if missing)."""
    return typer.Option("--out", "-o", help=help, callback=checked_by(check_output_folder))


def out_file(help: str):  # noqa: A002
    """``--out/-o`` as an output file (its folder must exist)."""
    return typer.Option("--out", "-o", help=help, callback=checked_by(check_output_file))


def json_file(help: str):  # noqa: A002
    """``--json`` as an output file (its folder must exist)."""
    return typer.Option("--json", help=help, callback=checked_by(check_output_file))


Samples = Annotated[int | None, typer.Option(
    "--samples", "-n",
    help="Monte Carlo samples (default: the study's; with --resume: the stored campaign's).")]
Workers = Annotated[int | None, typer.Option(
    "--workers", "-w",
    help="Local Dask worker processes for the campaign (default, 0: none, run in this process).")]
Scheduler = Annotated[str | None, typer.Option("--scheduler", help="Existing Dask scheduler, tcp://HOST:PORT.")]
Resume = Annotated[bool, typer.Option("--resume", help="Finish an interrupted campaign in --out.")]
ShowProgress = Annotated[bool, typer.Option("--progress/--no-progress", help="Progress bars on stderr.")]
AnalysisWorkers = Annotated[int | None, typer.Option(
    "--analysis-workers", "-j", callback=checked_by(check_analysis_workers),
    help="Processes for the analyses and figures (default: one per core; 0: in this process).")]
SelectLikelihood = Annotated[str | None, typer.Option(
    "--select-likelihood",
    help="ppc: the best-ranked family whose posterior predictive check passes (default); rank: the best by "
    "SSE, as the thesis.")]
Functional = Annotated[str | None, typer.Option(
    "--functional",
    help="What a decision is made on: coverage (H0: P(d <= eps) >= --coverage, the default), mean, median, "
    "quantile:Q, or location (the family's θ_l, as the thesis).")]
Coverage = Annotated[float | None, typer.Option(
    "--coverage", help="c of the coverage functional: at least this share of the conditions within eps "
    "(0.95).")]
Priors = Annotated[str | None, typer.Option(
    "--priors", help="Nuisance priors of the family-based tests: default, or thesis (Eq. 5.2, 5.3).")]
StudyFamily = Annotated[str | None, typer.Option(
    "--family",
    help="What the functional's decision rests on: none (family-free, the default), auto (averaged over the "
    "best-ranked families), selected (the chosen family) or a family name.")]
PriorSensitivity = Annotated[bool, typer.Option(
    "--prior-sensitivity",
    help="Also give the thesis's log10 B01, κ and decision under other priors of θ (U(0, 0.5), Beta(1, 5), "
    "half-normal) and 10× wider and narrower nuisance priors, flagging a decision that flips.")]
Thesis = Annotated[bool, typer.Option(
    "--thesis", help="Decide by the thesis's test on θ_l with its priors and its SSE selection; the "
    "functional stands beside it.")]
DemoThesis = Annotated[bool, typer.Option(
    "--thesis", help="The thesis's own study instead (Table 5.1 values, Table 5.2 test cases, no "
    "calibration), decided by the thesis's test on θ_l with its priors and its SSE selection.")]


def analysis_options(study, *, thesis: bool = False, **given):
    """The study's analysis options: its ``[analysis]`` section, with the options given on the command
    line on top (``None``: not given) and, with ``--thesis``, the thesis's rule, priors and selection."""
    from bayesval.study import AnalysisOptions

    changes = {k: v for k, v in given.items() if v is not None}
    if thesis:
        changes = {"rule": "thesis", "priors": "thesis", "select": "rank", **changes}
    return AnalysisOptions.from_study(study, source=SOURCE, **changes)
McMethod = Annotated[str | None, typer.Option(
    "--mc-method", callback=checked_by(check_mc_method),
    help="Model comparison: default (exact integration) or model-index (the thesis's hierarchical model).")]
Column = Annotated[str, typer.Option("--column", "-c", help="CSV column holding the observations.")]
Seed = Annotated[int | None, typer.Option("--seed", help="Random seed (default: fresh entropy).")]
Payload = Annotated[float | None, typer.Option(
    "--payload", help="Payload fraction p in [0, 1] (0-24 t on the semitrailer; default 0).")]
SetOverrides = Annotated[list[str] | None, typer.Option(
    "--set", help="Model parameter override NAME=VALUE, e.g. Ccy11=10.64 (repeatable).")]
