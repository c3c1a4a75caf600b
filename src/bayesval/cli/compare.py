"""`bayesval compare`: the 90° turn for the reference and the abstract model at one payload, with the
metrics of both and their relative difference d_x = |x_A − x_I|/x_I (thesis Eq. 4.1)."""

from __future__ import annotations

import numpy as np
from rich.console import Console
from rich.table import Table

from bayesval.cli._app import command, stdout_console
from bayesval.cli.options import Payload, SetOverrides


@command("compare")
def compare(payload: Payload = None, set_: SetOverrides = None) -> None:
    """Simulate the 90° turn with both models (the reference drives the abstract model's speed, axle
    loads and added masses, §5.2.1) and print the metrics side by side; --set overrides parameters of
    the abstract model."""
    from bayesval.cli.simulate import check_payload, simulate_abstract_cli, simulate_reference
    from bayesval.manoeuvres import NinetyDegreeTurn
    from bayesval.metrics import UNITS, compute_metrics
    from bayesval.vehicles.outputs import DEFAULT_DT
    from bayesval.vehicles.params import parse_assignments

    man = NinetyDegreeTurn()
    overrides = parse_assignments(set_)
    p = check_payload(0.0 if payload is None else payload)
    ref = simulate_reference(p, man, DEFAULT_DT, {})
    abstract = simulate_abstract_cli(p, man, DEFAULT_DT, overrides, reference_run=ref)
    m_ref = compute_metrics(ref, man)
    m_abs = compute_metrics(abstract, man)
    table = Table(title=f"90° turn, payload {p:g} ({p * 24:g} t)"
                        + (f", abstract with {', '.join(set_)}" if set_ else ""))
    for col, justify in (("metric", "left"), ("units", "left"), ("reference", "right"),
                         ("abstract", "right"), ("d_x [%]", "right")):
        table.add_column(col, justify=justify)
    for key in m_ref.data_vars:
        xi, xa = float(m_ref[key].values[0]), float(m_abs[key].values[0])
        with np.errstate(invalid="ignore", divide="ignore"):
            d = abs(xa - xi) / abs(xi) * 100 if xi != 0 else np.nan
        table.add_row(key, UNITS[key], f"{xi:.5g}", f"{xa:.5g}", f"{d:.2f}")
    stdout_console().print(table)
    for name, run in (("reference", ref), ("abstract", abstract)):
        if bool(run["failed"].values[0]):
            Console(stderr=True).print(f"{name} run failed: {run['failure_reason'].values[0]}",
                                       style="yellow", markup=False, highlight=False)
