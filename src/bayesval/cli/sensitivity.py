"""`bayesval sensitivity`: global sensitivity (Sobol' or Morris, through SALib) of a study's d, x_A and
x_I to its uncertain parameters; writes ``sensitivity.json`` and ``sensitivity.png`` to --out."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from bayesval.cli._app import command, stdout_console
from bayesval.cli.options import out_folder

#: default base samples (Sobol': N, runs N·(k+2)) and trajectories (Morris: runs N·(k+1))
DEFAULT_SAMPLES = {"sobol": 512, "morris": 64}


@command("sensitivity")
def sensitivity(
    out: Annotated[Path, out_folder("Output folder (sensitivity.json, sensitivity.png).")],
    study: Annotated[
        Path | None, typer.Argument(help="Study TOML file (default: the packaged thesis study).")
    ] = None,
    method: Annotated[str, typer.Option("--method", help="sobol (S1, ST with bootstrap intervals) or "
                                        "morris (mu*, sigma).")] = "sobol",
    samples: Annotated[int | None, typer.Option(
        "--samples", "-n", help="Sobol': base samples N, a power of 2 (runs N·(k+2), default 512); Morris: "
        "trajectories (runs N·(k+1), default 64).")] = None,
) -> None:
    """Which uncertain parameters drive the model's error d (and x_A, x_I), per test case and metric."""
    from bayesval.campaign import load_study
    from bayesval.report.sensitivity import sensitivity_bars
    from bayesval.serialize import jsonable
    from bayesval.study.sensitivity import study_sensitivity

    loaded = load_study(study)
    out.mkdir(parents=True, exist_ok=True)
    n = DEFAULT_SAMPLES.get(method, 512) if samples is None else samples
    result = study_sensitivity(loaded, method=method, samples=n)
    (out / "sensitivity.json").write_text(json.dumps(jsonable(result), indent=1) + "\n", encoding="utf-8")
    (out / "sensitivity.png").write_bytes(sensitivity_bars(result["indices"], method))
    console = stdout_console(120)
    main = "ST" if method == "sobol" else "mu_star"
    params = list(result["parameters"])
    t = Table(title=f"{loaded.name} — {'total Sobol index ST' if method == 'sobol' else 'Morris mu*'} of d "
                    f"({result['runs']} runs)", title_justify="left")
    for col in ("test case", "metric", *params):
        t.add_column(col, justify="left" if col in ("test case", "metric") else "right", no_wrap=True)
    for tc, by_metric in result["indices"].items():
        for m, v in by_metric.items():
            t.add_row(tc, m, *(_fmt(v[p][main], v[p][f"{main}_conf"]) for p in params))
    console.print(t)
    console.print(f"written to {out / 'sensitivity.json'} and {out / 'sensitivity.png'}", markup=False,
                  highlight=False)


def _fmt(value: float, conf: float) -> str:
    if not math.isfinite(value):
        return "–"
    return f"{value:.3g} ± {conf:.2g}" if math.isfinite(conf) else f"{value:.3g}"
