"""Run CSV files: one row per time step, SI units, the columns of ``bayesval simulate``.

Layout::

    # bayesval run
    # model: abstract
    # manoeuvre: {"type": "NinetyDegreeTurn", "amplitude": 0.07, ...}
    # failure: 1 state became non-finite at t = 3.2 s        (one line per failed sample)
    # units: [1,]s,rad,m/s,rad/s,...,N[,1,...,1][,kg,kg]
    # validity: 0 1 3.49 wheel lift: |LTR| = 1 on ... at t = 3.49 s   (sample, flags, time, reason)
    [sample,]t,steer,vx1,yaw_rate1,...,fz_23[,roll1,...,ltr_tridem][,m_add1,m_add2]
    0,0.0,...

Columns: ``t`` [s], every variable of :data:`bayesval.vehicles.outputs.VARIABLES` and those of
:data:`~bayesval.vehicles.outputs.OPTIONAL_VARIABLES` the run has (units there); one ``validity`` line
per sample outside the reference model's validity envelope (:mod:`bayesval.vehicles.reference.validity`);
``m_add1``, ``m_add2`` [kg] (constant per sample) when the run has them, so that a reference run can
drive the abstract model (``--inputs-from``); a ``sample`` column only when the run has several
samples. The ``units`` comment gives each column's unit, in the order of the columns (so that in a
spreadsheet each unit sits above its column); the column names stay bare. Reading checks it: a file
whose units line gives another unit for a column (``vx1`` in km/h) is refused, not misread; a file
without it (older files, other tools) is read as SI. The ``manoeuvre`` comment lets
``bayesval metrics`` find the plateau of M_f; CSVs written by other tools may omit it, and then the
steering column is taken as a tabulated input whose plateau is the span in which |δ| stays at its
maximum.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import xarray as xr

from bayesval import manoeuvres as mn
from bayesval.errors import ParameterError
from bayesval.vehicles.outputs import OPTIONAL_VARIABLES, VARIABLES, make_dataset

SAMPLE_VARS = ("m_add1", "m_add2")
#: unit of every column a run CSV may have (SI; "1": a count or a ratio)
UNITS: dict[str, str] = {"sample": "1", "t": "s",
                         **{v: u for v, (u, _) in {**VARIABLES, **OPTIONAL_VARIABLES}.items()},
                         **dict.fromkeys(SAMPLE_VARS, "kg")}
_MANOEUVRE_TYPES = {cls.__name__: cls for cls in (mn.Manoeuvre, mn.TabulatedSteer, *mn.MANOEUVRES.values())}


def manoeuvre_to_json(manoeuvre: mn.Manoeuvre) -> str:
    """The manoeuvre as one JSON line: its class name and its fields."""
    return json.dumps({"type": type(manoeuvre).__name__, **dataclasses.asdict(manoeuvre)})


def manoeuvre_from_json(text: str, source: str | None = None) -> mn.Manoeuvre:
    """Inverse of :func:`manoeuvre_to_json`."""
    try:
        spec = json.loads(text)
        cls = _MANOEUVRE_TYPES[spec.pop("type")]
    except (ValueError, KeyError, AttributeError) as exc:
        raise ParameterError("manoeuvre", text, f"cannot read the manoeuvre line ({exc})", source) from None
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in spec.items()}
    return cls(**kwargs)


def write_run_csv(run: xr.Dataset, path: str | Path, manoeuvre: mn.Manoeuvre | None = None) -> None:
    """Write a (sample, time) run Dataset to ``path`` (see the module docstring for the layout)."""
    n, n_t = run.sizes["sample"], run.sizes["time"]
    t = run["time"].values
    series = [*VARIABLES, *(v for v in OPTIONAL_VARIABLES if v in run)]
    cols: list[str] = ["t", *series]
    blocks = [np.broadcast_to(t, (n, n_t))] + [np.broadcast_to(run[v].values, (n, n_t)) for v in series]
    for v in SAMPLE_VARS:
        if v in run:
            cols.append(v)
            blocks.append(np.broadcast_to(run[v].values[:, None], (n, n_t)))
    if n > 1:
        cols.insert(0, "sample")
        blocks.insert(0, np.broadcast_to(np.arange(n)[:, None], (n, n_t)))
    table = np.stack([np.asarray(b, dtype=float).reshape(-1) for b in blocks], axis=1)
    header = ["bayesval run", f"model: {run.attrs.get('model', '')}"]
    if manoeuvre is not None:
        header.append(f"manoeuvre: {manoeuvre_to_json(manoeuvre)}")
    if "failed" in run:
        for i in np.flatnonzero(run["failed"].values):
            header.append(f"failure: {i} {run['failure_reason'].values[i]}")
    header.append("units: " + ",".join(UNITS[c] for c in cols))
    if "validity" in run:
        for i in np.flatnonzero(run["validity"].values):
            header.append(f"validity: {i} {int(run['validity'].values[i])} "
                          f"{run['validity_time'].values[i]:.10g} {run['validity_reason'].values[i]}")
    fmt = ["%d" if c == "sample" else "%.10g" for c in cols]
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("".join(f"# {line}\n" for line in header))
        fh.write(",".join(cols) + "\n")
        np.savetxt(fh, table, delimiter=",", fmt=fmt)


def infer_plateau(t: np.ndarray, steer: np.ndarray, rtol: float = 1e-6) -> tuple[float, float] | None:
    """The span [s] in which |δ| stays within ``rtol`` of its maximum (first contiguous run), or None."""
    peak = np.max(np.abs(steer))
    if peak == 0:
        return None
    at_max = np.abs(steer) >= peak * (1 - rtol)
    k0 = int(np.argmax(at_max))
    k1 = k0 + int(np.argmin(at_max[k0:])) - 1 if not at_max[k0:].all() else t.size - 1
    return (float(t[k0]), float(t[k1])) if k1 > k0 else None


def check_units(line: str, cols: list[str], source: str) -> None:
    """The ``# units:`` line gives one unit per column, and bayesval's unit for every column it
    reads (an empty unit is taken as bayesval's; columns it does not read may have any)."""
    units = [u.strip() for u in line.split(",")]
    if len(units) != len(cols):
        raise ParameterError("units", line, f"gives {len(units)} units for {len(cols)} columns", source)
    for col, unit in zip(cols, units, strict=True):
        if unit and col in UNITS and unit != UNITS[col]:
            raise ParameterError(col, unit, f"the units line gives this column in {unit}; bayesval reads it "
                                 f"in {UNITS[col]} (SI): convert the column and its unit", source)


def read_run_csv(path: str | Path) -> tuple[xr.Dataset, mn.Manoeuvre]:
    """Read a run CSV into a (sample, time) Dataset and the manoeuvre it was run with.

    Raises :class:`ParameterError` naming the file and the missing/bad column or value.
    """
    source = str(path)
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise ParameterError("RUN.csv", source, f"cannot read the file ({exc.strerror})", source) from None
    meta = {}
    failures: dict[int, str] = {}
    validity: dict[int, tuple[int, float, str]] = {}
    body_start = 0
    for k, line in enumerate(lines):
        if not line.startswith("#"):
            body_start = k
            break
        key, _, value = line[1:].strip().partition(":")
        if key == "failure":
            idx, _, reason = value.strip().partition(" ")
            failures[int(idx)] = reason
        elif key == "validity":
            idx, flags, when, reason = value.strip().split(" ", 3)
            validity[int(idx)] = (int(flags), float(when), reason)
        elif value:
            meta[key.strip()] = value.strip()
    if body_start >= len(lines):
        raise ParameterError("header", source, "no column header line found", source)
    cols = [c.strip() for c in lines[body_start].split(",")]
    missing = [c for c in ("t", *VARIABLES) if c not in cols]
    if missing:
        raise ParameterError(missing[0], source, f"missing column(s) {missing}", source)
    if "units" in meta:
        check_units(meta["units"], cols, source)
    try:
        table = np.loadtxt(lines[body_start + 1:], delimiter=",", ndmin=2)
    except ValueError as exc:
        raise ParameterError("RUN.csv", source, f"not a numeric table ({exc})", source) from None
    if table.shape[0] < 2 or table.shape[1] != len(cols):
        raise ParameterError("RUN.csv", source, f"expected >= 2 rows of {len(cols)} values", source)
    col = {c: table[:, j] for j, c in enumerate(cols)}
    sample = col["sample"].astype(int) if "sample" in col else np.zeros(table.shape[0], int)
    n = int(sample.max()) + 1
    n_t = table.shape[0] // n
    if n * n_t != table.shape[0] or np.any(sample != np.repeat(np.arange(n), n_t)):
        raise ParameterError("sample", source, "rows must be grouped by sample with equal lengths", source)
    t = col["t"][:n_t]
    if np.any(np.diff(t) <= 0) or not np.all(np.isfinite(t)):
        raise ParameterError("t", source, "time column must be finite and strictly increasing", source)
    data = {v: col[v].reshape(n, n_t) for v in VARIABLES}
    failed = np.zeros(n, bool)
    failed[list(failures)] = True
    run = make_dataset(t, data, model=meta.get("model", ""), attrs={"source": source}, failed=failed,
                       failure_reason=[failures.get(i, "") for i in range(n)])
    for v in OPTIONAL_VARIABLES:
        if v in col:
            run[v] = (("sample", "time"), col[v].reshape(n, n_t), dict(zip(("units", "long_name"),
                                                                         OPTIONAL_VARIABLES[v], strict=True)))
    for v in SAMPLE_VARS:
        if v in col:
            run[v] = ("sample", col[v].reshape(n, n_t)[:, 0], {"units": "kg"})
    if validity:
        from bayesval.vehicles.reference.validity import Validity

        fields = [validity.get(i, (0, np.nan, "")) for i in range(n)]
        run.update(Validity(np.array([f[0] for f in fields]), np.array([f[1] for f in fields]),
                            [f[2] for f in fields]).variables())
    if "manoeuvre" in meta:
        manoeuvre = manoeuvre_from_json(meta["manoeuvre"], source)
    else:
        steer = data["steer"][0]
        manoeuvre = mn.TabulatedSteer.from_arrays(t, steer, speed=float(np.nanmean(data["vx1"][0])),
                                                  plateau=infer_plateau(t, steer), name="tabulated")
    return run, manoeuvre
