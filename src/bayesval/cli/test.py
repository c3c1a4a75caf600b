"""`bayesval test DATA.csv [--column d] --family NAME --eps E`: the Bayesian interval hypothesis tests
of one metric — parameter estimation (HDI vs ROPE, §4.4), model comparison (B01, κ, §4.5) and the
posterior predictive check (Eq. 2.5) — printed as a decision table, optionally written as JSON."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from bayesval.cli._app import command, stdout_console
from bayesval.cli.options import Column, McMethod, Seed, check_mc_method, checked_by, json_file
from bayesval.errors import ParameterError


def run_tests(y, family: str, eps: float, method: str = "default", prior_h0: float = 0.5,
              threshold: float = 0.9, random_seed: int | None = None, source: str = "argument") -> dict:
    """The three analyses of one metric as the JSON sections ``parameter_estimation``,
    ``model_comparison`` and ``ppc``."""
    from bayesval.hypothesis import model_comparison, parameter_estimation, posterior_predictive_check

    pe = parameter_estimation(y, family, eps, random_seed=random_seed, source=source)
    mc = model_comparison(y, family, eps, prior_h0, method=method, threshold=threshold,
                          random_seed=random_seed, source=source)
    ppc = posterior_predictive_check(y, family, pe, random_seed=random_seed)
    return {"data": {"source": source, "n": int(len(y))}, "family": family, "eps": eps,
            "parameter_estimation": pe.to_dict(), "model_comparison": mc.to_dict(), "ppc": ppc.to_dict()}


def _table(out: dict):
    from rich.table import Table

    pe, mc, ppc = out["parameter_estimation"], out["model_comparison"], out["ppc"]
    t = Table(title=f"{out['family']}, ε = {out['eps']:g}, n = {out['data']['n']}")
    t.add_column("test")
    t.add_column("result")
    t.add_column("decision")
    lo, hi = pe["hdi"]
    t.add_row("parameter estimation", f"{pe['hdi_prob']:.0%} HDI [{lo:.4g}, {hi:.4g}], "
              f"P(θ ≤ ε | y) = {pe['p_h0']:.4g} ({pe['method']})", pe["decision"])
    bf = mc["bf01_bound"] or (f"B01 = {mc['bf01']:.4g}" if mc["bf01"] is not None else "")
    err = mc["log10_bf01_error"]
    err_s = f" ± {err:.2g}" if err is not None else ""
    t.add_row("model comparison", f"log10 B01 = {mc['log10_bf01']:.4g}{err_s} {bf}; κ = "
              f"{100 * mc['confidence']:.2f} %; {mc['category']} ({mc['method']})", mc["decision"])
    pv = ", ".join(f"{k} {v:.2f}" for k, v in ppc["p_values"].items())
    t.add_row("posterior predictive", f"p-values: {pv}", "biased" if ppc["biased"] else "ok")
    return t


@command("test")
def test(
    data: Annotated[Path, typer.Argument(help="CSV file with a header line.")],
    family: Annotated[str, typer.Option("--family", help="Likelihood family (scipy.stats name, e.g. beta).")],
    eps: Annotated[float, typer.Option("--eps", help="Upper limit ε of the ROPE [0, ε] (Table 5.4).")],
    column: Column = "d",
    mc_method: McMethod = None,
    method: Annotated[str | None, typer.Option(
        "--method", hidden=True, callback=checked_by(check_mc_method), help="Old name of --mc-method."
    )] = None,
    prior_h0: Annotated[float, typer.Option("--prior-h0", help="Prior probability of H0.")] = 0.5,
    threshold: Annotated[float, typer.Option("--threshold", help="κ needed for 'valid' (§4.5).")] = 0.9,
    seed: Seed = None,
    json_out: Annotated[Path | None, json_file("Write the results as JSON here.")] = None,
) -> None:
    """Bayesian interval hypothesis tests of H0: θ_l ≤ ε for the data in one CSV column."""
    from bayesval.likelihood.data import read_column

    if method is not None and mc_method is not None and method != mc_method:
        raise ParameterError("--method", method, f"is the old name of --mc-method, given as {mc_method!r}; "
                             "give one of them", "command line")
    y = read_column(data, column)
    out = run_tests(y, family, eps, mc_method or method or "default", prior_h0, threshold, seed,
                    source=f"{data}:{column}")
    if json_out is not None:
        json_out.write_text(json.dumps(out, indent=2))
    console = stdout_console()
    console.print(_table(out))
    for section in ("parameter_estimation", "model_comparison"):
        for w in out[section]["warnings"]:
            console.print(f"[yellow]warning ({section.replace('_', ' ')}):[/yellow] {escape(str(w))}")
    console.print(out["ppc"]["note"], markup=False, highlight=False)
    if json_out is not None:
        console.print(f"wrote {json_out}", markup=False, highlight=False)
