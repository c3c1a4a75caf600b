"""`bayesval calibrate STUDY.toml --out DIR`: Bayesian calibration of the abstract model against the
study's reference on calibration manoeuvres (``docs/calibration.md``); writes calibration.json,
calibrated.toml (only when the sampler converged), plots and calibration.html to DIR."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from bayesval.cli._app import command, stdout_console
from bayesval.cli.options import Seed, ShowProgress, out_folder
from bayesval.progress import reporting

#: exit code of a calibration whose sampler did not converge (its results are written, no calibrated.toml)
EXIT_NOT_CONVERGED = 1


def _names(text: str | None) -> list[str] | None:
    """``"Ccy11,Ccy12"`` → ``["Ccy11", "Ccy12"]`` (``None`` or empty: the study's / the defaults)."""
    if text is None:
        return None
    names = [n.strip() for n in text.split(",") if n.strip()]
    return names or None


def result_table(result) -> Table:
    """Posterior mean, sd, 95 % HDI, R-hat and identifiability per estimated parameter."""
    t = Table(title=f"{result.study.name}: calibrated parameters", title_justify="left")
    for col in ("parameter", "before", "mean", "sd", "95 % HDI", "R-hat", "ESS", "identifiable"):
        t.add_column(col, justify="left" if col in ("parameter", "identifiable") else "right")
    for s in result.parameters.values():
        t.add_row(s.label, f"{s.start:.4g}", f"{s.mean:.4g}", f"{s.sd:.3g}",
                  f"[{s.hdi[0]:.4g}, {s.hdi[1]:.4g}]", f"{s.rhat:.4f}", f"{s.ess_bulk:.0f}",
                  "yes" if s.identifiable else "NO")
    return t


@command("calibrate")
def calibrate(
    study: Annotated[Path, typer.Argument(exists=True, dir_okay=False, help="Study config (TOML).")],
    out: Annotated[Path, out_folder("Output folder (calibration.json, calibrated.toml, plots, HTML).")],
    params: Annotated[str | None, typer.Option(
        "--params", help="Parameters to estimate, comma-separated; NAME=NAME=... ties a group to one "
                         "value (default: the study's [calibration] params, else the five Ccy and the five "
                         "k).")] = None,
    manoeuvres: Annotated[str | None, typer.Option(
        "--manoeuvres", help="Calibration manoeuvres by label, comma-separated (default: the study's, else "
                             "step-steer,ramp-steer).")] = None,
    samples: Annotated[int | None, typer.Option(
        "--samples", "-n",
        help="Posterior draws in total over the walkers (default: the study's, 8000).")] = None,
    seed: Seed = None,
    progress: ShowProgress = True,
) -> None:
    """Estimate abstract-model parameters from reference runs on calibration manoeuvres (not the
    validation manoeuvre): posterior means, sd, 95 % HDI, R-hat, identifiability; calibrated.toml is
    ready for `bayesval run`."""
    from bayesval.calibration import calibrate as run_calibration
    from bayesval.calibration import write_calibration
    from bayesval.campaign import load_study

    spec = load_study(study)
    with reporting(progress) as bars:
        result = run_calibration(spec, params=_names(params), manoeuvres=_names(manoeuvres), draws=samples,
                                 seed=seed, progress=bars)
    paths = write_calibration(result, out)
    console = stdout_console(120)
    console.print(result_table(result))
    for w in result.warnings:
        console.print(f"warning: {w}", style="yellow", markup=False, highlight=False)
    console.print(f"calibration: {result.seconds:.1f} s; wrote {', '.join(p.name for p in paths.values())} "
                  f"in {out}", markup=False, highlight=False)
    if not result.converged:
        console.print("not converged: calibrated.toml is not written", style="bold red", markup=False)
        raise typer.Exit(EXIT_NOT_CONVERGED)
