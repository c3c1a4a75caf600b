"""`bayesval test DATA.csv --column d --eps E --family NAME|auto|none [--functional F]`: the Bayesian
hypothesis tests of one column of d, printed as a decision table, optionally written as JSON.

* ``functional``: the hypothesis on a functional of d — ``location`` (the family's θ_l, the thesis,
  the default), ``mean``, ``median``, ``quantile:Q`` or ``coverage`` (H0: P(d ≤ ε) ≥ ``--coverage``) —
  by one family (``--family NAME``), averaged over the best-ranked families (``auto``) or family-free
  (``none``: the Bayesian bootstrap and the binomial coverage test);
* beside it, the thesis's test on θ_l (parameter estimation, §4.4; model comparison, §4.5) with its
  posterior predictive check (Eq. 2.5), on ``NAME`` or, for ``auto``/``none``, on the best-ranked
  family whose fit is not degenerate.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.markup import escape

from bayesval.cli._app import command, stdout_console
from bayesval.cli.options import (
    Column,
    McMethod,
    Priors,
    PriorSensitivity,
    Seed,
    check_mc_method,
    checked_by,
    json_file,
)
from bayesval.errors import ParameterError

SOURCE = "command line"


def run_tests(y, family: str, eps: float, method: str = "default", prior_h0: float = 0.5,
              threshold: float = 0.9, random_seed: int | None = None, source: str = "argument", *,
              functional: str = "location", coverage: float | None = None, priors: str = "default",
              sensitivity: bool = False) -> dict:
    """The JSON document of ``bayesval test``: ``data``, ``family``, ``eps``, the thesis's
    ``parameter_estimation``, ``model_comparison`` and ``ppc`` on θ_l of ``family`` (null with a
    ``thesis_reason`` where no family can carry them, e.g. constant data), and ``functional``."""
    from bayesval.hypothesis import model_comparison, parameter_estimation, posterior_predictive_check
    from bayesval.hypothesis.functionals import checked_data, is_point_mass, parse_functional
    from bayesval.hypothesis.inference import functional_hypothesis
    from bayesval.likelihood.families import FAMILIES, get_family

    y = checked_data(y, source)
    if coverage is not None and functional != "coverage":
        raise ParameterError("--coverage", coverage, f"goes with --functional coverage, not {functional!r}",
                             SOURCE)
    f = parse_functional(f"coverage:{coverage}" if coverage is not None else functional, SOURCE)
    if family not in ("auto", "none") and family not in FAMILIES:
        raise ParameterError("--family", family, "must be auto, none or one of "
                             f"{', '.join(sorted(FAMILIES))}", SOURCE)
    if f.kind == "location" and family in ("auto", "none"):
        raise ParameterError("--functional", "location", "θ_l is a parameter of one family; with --family "
                             f"{family} test mean, median, quantile:Q or coverage", SOURCE)
    fam = get_family(family, priors=priors) if family in FAMILIES else None
    if fam is not None:
        fam.check_support(y, source)       # before any quadrature or sampler starts
    common = {"prior_h0": prior_h0, "threshold": threshold, "random_seed": random_seed}
    extra = {"priors": priors} if family == "auto" else {}
    result = functional_hypothesis(y, f, eps, fam if fam is not None else family, **common, **extra,
                                   source=source)
    out: dict[str, Any] = {"data": {"source": source, "n": int(y.size)}, "family": family, "eps": eps,
                           "priors": priors, "parameter_estimation": None, "model_comparison": None,
                           "ppc": None}
    thesis = fam
    if thesis is None and not is_point_mass(y):
        from bayesval.likelihood.ranking import rank_families

        ranking = rank_families(y, source=source)
        row = (ranking.candidates or ranking.ranked or [None])[0]
        thesis = get_family(row.family, priors=priors) if row is not None else None
    if is_point_mass(y):
        out["thesis_reason"] = (f"the data are constant (d ≡ {y[0]:g}): no likelihood family can be "
                                "fitted; the functional's point mass answers the hypothesis")
    elif thesis is not None:
        pe = parameter_estimation(y, thesis, eps, random_seed=random_seed, source=source)
        mc = model_comparison(y, thesis, eps, prior_h0, method=method, threshold=threshold,
                              random_seed=random_seed, source=source)
        ppc = posterior_predictive_check(y, thesis, pe, random_seed=random_seed)
        out.update(family=thesis.name if fam is None else family, parameter_estimation=pe.to_dict(),
                   model_comparison=mc.to_dict(), ppc=ppc.to_dict())
        if fam is None:
            out["thesis_family"] = thesis.name
        if sensitivity:
            from bayesval.hypothesis.prior_sensitivity import prior_sensitivity

            out["prior_sensitivity"] = prior_sensitivity(y, thesis, eps, prior_h0=prior_h0,
                                                         threshold=threshold, source=source).to_dict()
    out["functional"] = result.to_dict()
    return out


def _names(columns: str, column: str) -> list[str]:
    names = [c.strip() for c in columns.split(",") if c.strip()]
    if len(names) < 2 or len(set(names)) != len(names):
        raise ParameterError("--columns", columns, "give at least two different column names, "
                             "comma-separated", SOURCE)
    if column != "d" and column not in names:
        raise ParameterError("--column", column, "goes with one column; with --columns name them all there",
                             SOURCE)
    return names


def _limits(eps: str, m: int) -> list[float]:
    """ε per column from ``--eps``: one number for all, or ``m`` comma-separated ones."""
    from bayesval.hypothesis._inputs import as_eps

    parts = [p.strip() for p in str(eps).split(",")]
    if len(parts) not in (1, m):
        raise ParameterError("--eps", eps, f"give one limit for all columns or one per column ({m})", SOURCE)
    return [as_eps(p, SOURCE) for p in parts] * (m if len(parts) == 1 else 1)


def run_joint(columns: dict[str, np.ndarray], limits: list[float], functional: str, coverage: float | None,
              threshold: float, seed: int | None, source: str) -> dict:
    """The ``joint`` section of ``bayesval test --columns``: the joint hypothesis
    (:func:`bayesval.hypothesis.joint.joint_hypothesis`) on the columns' rows, each with its ε."""
    from bayesval.hypothesis.joint import joint_hypothesis

    f = f"coverage:{coverage}" if coverage is not None else functional
    return joint_hypothesis(np.column_stack(list(columns.values())), f, limits, names=list(columns),
                            threshold=threshold, random_seed=seed, source=source).to_dict()


def _two_sample(data: Path, against: Path, column: str, eps: str, family: str, functional: str,
                threshold: float, seed: int | None, json_out: Path | None) -> None:
    """``bayesval test A.csv --against M.csv``: the two-sample test of the relative difference of F."""
    from bayesval.hypothesis._inputs import as_eps
    from bayesval.hypothesis.two_sample import two_sample_hypothesis
    from bayesval.likelihood.data import read_column
    from bayesval.likelihood.families import FAMILIES, get_family

    if family not in ("auto", "none") and family not in FAMILIES:
        raise ParameterError("--family", family, "must be auto, none or one of "
                             f"{', '.join(sorted(FAMILIES))}", SOURCE)
    a, m = read_column(data, column), read_column(against, column)
    result = two_sample_hypothesis(a, m, functional, as_eps(eps, SOURCE),
                                   family=get_family(family) if family in FAMILIES else family,
                                   threshold=threshold, random_seed=seed, source=f"{data}:{column}",
                                   against_source=f"{against}:{column}")
    out = {"data": {"source": f"{data}:{column}", "n": int(a.size)},
           "against": {"source": f"{against}:{column}", "n": int(m.size)}, "family": family,
           "eps": result.eps, "two_sample": result.to_dict()}
    if json_out is not None:
        json_out.write_text(json.dumps(out, indent=2))
    console = stdout_console()
    console.print(_table({"functional": out["two_sample"], "data": {"n": int(a.size + m.size)},
                          "parameter_estimation": None, "model_comparison": None, "ppc": None}))
    for note in result.notes:
        console.print(f"[dim]note:[/dim] {escape(str(note))}")
    if json_out is not None:
        console.print(f"wrote {json_out}", markup=False, highlight=False)


def _sensitivity_table(rows: list[dict]):
    from rich.table import Table

    t = Table(title="prior sensitivity of the thesis's model comparison", title_justify="left")
    for name in ("prior", "log10 B01", "κ", "decision"):
        t.add_column(name)
    for r in rows:
        if r["log10_bf01"] is None:
            t.add_row(r["prior"], "–", "–", r["reason"] or "")
            continue
        t.add_row(r["prior"], f"{r['log10_bf01']:.5g} ± {r['log10_bf01_error']:.1g}",
                  f"{100 * r['kappa']:.2f} %", r["decision"] + (" (flips)" if r["flips"] else ""))
    return t


def _joint_table(j: dict):
    from rich.table import Table

    bound = {"lower": "≥ ", "upper": "≤ "}.get(j["p_h0_bound"] or "", "")
    t = Table(title=f"jointly: every column's H0 ({', '.join(j['columns'])}), n = {j['n']}, "
              "Bayesian bootstrap", title_justify="left")
    for name in ("column", "P(H0 | d)"):
        t.add_column(name)
    for name, p in j["marginal_p_h0"].items():
        t.add_row(name, f"{p:.4g}")
    t.add_row("all (κ)", f"{bound}{j['p_h0']:.4g} → {j['decision']}")
    t.add_row("if independent", f"{j['product_of_marginals']:.4g}")
    return t


def _table(out: dict):
    from rich.table import Table

    f = out["functional"]
    how = {"none": "family-free", "auto": "family-averaged"}.get(f["family"], f["family"])
    t = Table(title=f"{f['h0']} by {how} inference, n = {out['data']['n']}", title_justify="left")
    for name in ("test", "result", "decision"):
        t.add_column(name)
    lo, hi = f["hdi"]
    t.add_row(f"{f['name']}: parameter estimation", f"{f['hdi_prob']:.0%} HDI [{lo:.4g}, {hi:.4g}], "
              f"P(H0 | d) = {f['p_h0']:.4g} ({f['method']})", f["decision_pe"])
    bf = (f"log10 B01 = {f['log10_bf01']:.4g}" if f["log10_bf01"] is not None
          else f"log10 B01 undefined ({f['log10_bf01_reason']})")
    t.add_row(f"{f['name']}: model comparison", f"{bf}; κ = {100 * f['kappa']:.2f} %", f["decision_mc"])
    for w in f.get("families") or []:
        p_h0 = "not computed (weight too small to matter)" if w["p_h0"] is None else f"{w['p_h0']:.3g}"
        t.add_row(f"  family {w['family']}", f"log evidence {w['log_evidence']:.6g}, weight "
                  f"{w['weight']:.3g}, P(H0 | d) = {p_h0}", "")
    pe, mc, ppc = out["parameter_estimation"], out["model_comparison"], out["ppc"]
    if pe is not None:
        plo, phi = pe["hdi"]
        t.add_row(f"thesis θ_l ({pe['family']}): parameter estimation", f"{pe['hdi_prob']:.0%} HDI "
                  f"[{plo:.4g}, {phi:.4g}], P(θ ≤ ε | d) = {pe['p_h0']:.4g} ({pe['method']})",
                  pe["decision"])
        bf = mc["bf01_bound"] or (f"B01 = {mc['bf01']:.4g}" if mc["bf01"] is not None else "")
        err = mc["log10_bf01_error"]
        err_s = f" ± {err:.2g}" if err is not None else ""
        t.add_row(f"thesis θ_l ({mc['family']}): model comparison",
                  f"log10 B01 = {mc['log10_bf01']:.4g}{err_s} {bf}; κ = {100 * mc['confidence']:.2f} %; "
                  f"{mc['category']} ({mc['method']})", mc["decision"])
        pv = ", ".join(f"{k} {v:.2f}" for k, v in ppc["p_values"].items() if v is not None)
        t.add_row("posterior predictive", f"p-values: {pv}", "biased" if ppc["biased"] else "ok")
    return t


@command("test")
def test(
    data: Annotated[Path, typer.Argument(help="CSV file with a header line.")],
    family: Annotated[str, typer.Option(
        "--family", help="Likelihood family (scipy.stats name, e.g. beta), auto (averaged over the "
        "best-ranked families) or none (family-free).")],
    eps: Annotated[str, typer.Option("--eps", help="The limit ε of d (Table 5.4); with --columns one per "
                                     "column, comma-separated (or one for all).")],
    column: Column = "d",
    columns: Annotated[str | None, typer.Option(
        "--columns", help="Comma-separated columns tested jointly: P(every column's H0 | d) on the same "
        "rows, family-free (Bayesian bootstrap, one weight vector for all), beside each column's tests.")]
    = None,
    functional: Annotated[str | None, typer.Option(
        "--functional", help="location (θ_l of the family, the thesis; the default), mean, median, "
        "quantile:Q or coverage (H0: P(d <= eps) >= --coverage); with --against mean (the default), "
        "median or quantile:Q.")] = None,
    against: Annotated[Path | None, typer.Option(
        "--against", help="CSV of measured (or reference) runs, not paired with DATA: H0: |F(DATA) - "
        "F(AGAINST)| / |F(AGAINST)| <= eps for the functional F of --column in both.")] = None,
    coverage: Annotated[float | None, typer.Option(
        "--coverage", help="c of --functional coverage (default 0.95).")] = None,
    priors: Priors = None,
    mc_method: McMethod = None,
    method: Annotated[str | None, typer.Option(
        "--method", hidden=True, callback=checked_by(check_mc_method), help="Old name of --mc-method."
    )] = None,
    prior_h0: Annotated[float, typer.Option("--prior-h0", help="Prior probability of H0.")] = 0.5,
    sensitivity: PriorSensitivity = False,
    threshold: Annotated[float, typer.Option("--threshold", help="κ needed for 'valid' (§4.5).")] = 0.9,
    seed: Seed = None,
    json_out: Annotated[Path | None, json_file("Write the results as JSON here.")] = None,
) -> None:
    """Bayesian hypothesis tests on one CSV column: the functional's, and the thesis's on θ_l."""
    from bayesval.likelihood.data import read_column

    if method is not None and mc_method is not None and method != mc_method:
        raise ParameterError("--method", method, f"is the old name of --mc-method, given as {mc_method!r}; "
                             "give one of them", SOURCE)
    if priors not in (None, "default", "thesis"):
        raise ParameterError("--priors", priors, "must be default or thesis (Eq. 5.2, 5.3)", SOURCE)
    if coverage is not None and not 0.0 < coverage < 1.0:
        raise ParameterError("--coverage", coverage, "must lie in (0, 1)", SOURCE)
    if against is not None:
        if columns is not None:
            raise ParameterError("--against", against, "compares one column of two files; drop --columns",
                                 SOURCE)
        _two_sample(data, against, column, eps, family, functional or "mean", threshold, seed, json_out)
        return
    functional = functional or "location"
    names = _names(columns, column) if columns is not None else [column]
    limits = _limits(eps, len(names))
    kwargs = dict(source="", functional=functional, coverage=coverage, priors=priors or "default")
    values = {name: read_column(data, name) for name in names}        # each column read once
    docs = {}
    for name, limit in zip(names, limits, strict=True):
        kwargs["source"] = f"{data}:{name}"
        docs[name] = run_tests(values[name], family, limit, mc_method or method or "default",
                               prior_h0, threshold, seed, **kwargs, sensitivity=sensitivity)
    if columns is None:
        out = docs[column]
    else:
        out = {"data": {"source": str(data), "n": docs[names[0]]["data"]["n"]}, "family": family,
               "eps": limits, "columns": docs,
               "joint": run_joint(values, limits, functional, coverage, threshold, seed, str(data))}
    if json_out is not None:
        json_out.write_text(json.dumps(out, indent=2))
    console = stdout_console()
    if columns is not None:
        for doc in docs.values():
            console.print(_table(doc))
        console.print(_joint_table(out["joint"]))
        if json_out is not None:
            console.print(f"wrote {json_out}", markup=False, highlight=False)
        return
    console.print(_table(out))
    for note in out["functional"]["notes"]:
        console.print(f"[dim]note ({escape(out['functional']['name'])}):[/dim] {escape(str(note))}")
    for section in ("parameter_estimation", "model_comparison"):
        for w in (out[section] or {}).get("warnings", []):
            console.print(f"[yellow]warning (thesis {section.replace('_', ' ')}):[/yellow] {escape(str(w))}")
    if out.get("thesis_reason"):
        console.print(out["thesis_reason"], markup=False, highlight=False)
    elif out["ppc"] is not None:
        console.print(out["ppc"]["note"], markup=False, highlight=False)
    if out.get("prior_sensitivity"):
        console.print(_sensitivity_table(out["prior_sensitivity"]))
    if json_out is not None:
        console.print(f"wrote {json_out}", markup=False, highlight=False)
