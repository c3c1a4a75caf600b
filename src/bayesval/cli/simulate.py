"""`bayesval simulate`: one run of either model to a CSV; the run helpers `bayesval compare` shares."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from bayesval.cli._app import command, stdout_console
from bayesval.cli.errors import print_warning
from bayesval.cli.options import Payload, SetOverrides, out_file
from bayesval.errors import ParameterError
from bayesval.manoeuvres import KMH, MANOEUVRES, Manoeuvre, make_manoeuvre, resolve_target
from bayesval.vehicles.outputs import DEFAULT_DT

MODELS = ("reference", "abstract")


def build_manoeuvre(name: str, steer_rad: float | None, speed_kmh: float | None,
                    duration: float | None, params: dict[str, float] | None = None) -> Manoeuvre:
    """The manoeuvre of the CLI options (None keeps the manoeuvre's default); ``params`` are the
    ``--param NAME=VALUE`` fields (SI units, as ``bayesval manoeuvres`` lists them)."""
    if steer_rad is not None and not np.isfinite(steer_rad):
        raise ParameterError("--steer-rad", steer_rad, "steering amplitude must be finite", "command line")
    if name not in MANOEUVRES:
        make_manoeuvre(name)  # the error naming the known manoeuvres
    known = {f.name for f in dataclasses.fields(MANOEUVRES[name])} - {"name"}
    given = {"amplitude": steer_rad, "speed": None if speed_kmh is None else speed_kmh * KMH,
             "duration": duration}
    for option, key in (("--steer-rad", "amplitude"), ("--speed-kmh", "speed"), ("--duration", "duration")):
        if given[key] is not None and key in (params or {}):
            raise ParameterError(option, given[key], f"also given as --param {key}=...; give one",
                                 "command line")
    if steer_rad is not None and "amplitude" not in known:
        raise ParameterError("--steer-rad", steer_rad, f"manoeuvre {name!r} has no amplitude; its "
                             f"parameters: {sorted(known)} (--param NAME=VALUE)", "command line")
    for key in params or {}:
        if key not in known:
            raise ParameterError(key, params[key], f"not a parameter of manoeuvre {name!r}; its parameters: "
                                 f"{sorted(known)} (see `bayesval manoeuvres`)", "--param")
    return make_manoeuvre(name, **{k: v for k, v in given.items() if v is not None}, **(params or {}))


def resolve_for(model: str, manoeuvre: Manoeuvre, payload: float, dt: float,
                overrides: dict[str, float]) -> Manoeuvre:
    """A ``target_ay`` manoeuvre with its amplitude set on the model that runs it (ISO 14791)."""
    def peak(m: Manoeuvre) -> float:
        run = (simulate_reference(payload, m, dt, overrides) if model == "reference"
               else simulate_abstract_cli(payload, m, dt, overrides))
        return float(np.max(np.abs(run["ay1"].values)))

    return resolve_target(manoeuvre, peak)


def check_payload(payload: float) -> float:
    """Payload fraction p ∈ [0, 1] (0–24 t on the semitrailer, §5.2.1)."""
    if not np.isfinite(payload) or not 0.0 <= payload <= 1.0:
        raise ParameterError("payload", payload, "payload fraction must be in [0, 1]", "--payload")
    return float(payload)


def simulate_reference(payload: float, manoeuvre: Manoeuvre, dt: float, overrides: dict[str, float]):
    """One reference run at payload fraction ``payload`` (the model is imported only when needed)."""
    from bayesval.vehicles.reference import ReferenceModel

    model = ReferenceModel()
    if overrides:
        model = ReferenceModel(params=model.params.with_overrides(source="--set", **overrides))
    return model.simulate({"payload_fraction": np.array([payload])}, manoeuvre, dt)


def simulate_abstract_cli(payload: float, manoeuvre: Manoeuvre, dt: float, overrides: dict[str, float],
                          reference_run=None):
    """One abstract run: driven by ``reference_run`` (speed, axle loads, m_add) if given, else constant
    speed and static loads, the payload (p · 24 t) added to the semitrailer mass at its CoG."""
    from bayesval.vehicles.inputs import DriveInputs
    from bayesval.vehicles.params import AbstractParams
    from bayesval.vehicles.single_track import simulate_abstract

    params = AbstractParams().with_overrides(source="--set", **overrides)
    if reference_run is not None:
        for v in ("m_add1", "m_add2"):
            if v not in reference_run:
                raise ParameterError(v, reference_run.attrs.get("source", "reference run"),
                                     "the reference run lacks this column (needed by --inputs-from)",
                                     reference_run.attrs.get("source"))
        inputs = DriveInputs.from_run(reference_run, closed_loop=manoeuvre.closed_loop)
        return simulate_abstract(params, manoeuvre, dt=dt, inputs=inputs)
    per_sample = None
    if payload > 0:
        from bayesval.vehicles.reference_params import ReferenceParams

        per_sample = {"m2": np.array([params.m2 + payload * ReferenceParams().payload_max])}
    return simulate_abstract(params, manoeuvre, dt=dt, n_samples=1, per_sample=per_sample)


@command("simulate")
def simulate(
    model: Annotated[str, typer.Option("--model", help=f"Vehicle model: {' or '.join(MODELS)}.")],
    out: Annotated[Path, out_file("Output CSV (SI units, one row per time step).")],
    manoeuvre: Annotated[str | None, typer.Option(
        help=f"One of {', '.join(MANOEUVRES)} (default ninety-degree-turn).")] = None,
    steer_rad: Annotated[float | None, typer.Option(help="Steering amplitude δ (rad).")] = None,
    speed_kmh: Annotated[float | None, typer.Option(help="Target speed (km/h).")] = None,
    duration: Annotated[float | None, typer.Option(help="Duration (s).")] = None,
    param: Annotated[list[str] | None, typer.Option(
        "--param", help="Manoeuvre parameter NAME=VALUE in SI units, e.g. frequency=0.4 (repeatable; "
                        "`bayesval manoeuvres` lists them).")] = None,
    payload: Payload = None,
    set_: SetOverrides = None,
    inputs_from: Annotated[Path | None, typer.Option(
        help="Reference run CSV whose speed, axle loads and added masses drive the abstract model "
             "(its manoeuvre and time step are used).")] = None,
    dt: Annotated[float | None, typer.Option(help=f"Time step in s (default {DEFAULT_DT}).")] = None,
) -> None:
    """Simulate one run of the reference or the abstract model and write it to a CSV.

    The abstract model without --inputs-from carries the payload (p · 24 t) in the semitrailer mass at
    its CoG, with static axle loads."""
    from bayesval.vehicles.csvio import read_run_csv, write_run_csv
    from bayesval.vehicles.params import parse_assignments

    if model not in MODELS:
        raise ParameterError("--model", model, f"choose one of {list(MODELS)}", "command line")
    overrides = parse_assignments(set_)
    p = check_payload(0.0 if payload is None else payload)
    reference_run = None
    if inputs_from is not None:
        if model != "abstract":
            raise ParameterError("--inputs-from", str(inputs_from),
                                 "only the abstract model takes inputs", "command line")
        given = [o for o, v in (("--manoeuvre", manoeuvre), ("--steer-rad", steer_rad),
                                ("--speed-kmh", speed_kmh), ("--duration", duration),
                                ("--payload", payload), ("--dt", dt), ("--param", param or None))
                 if v is not None]
        if given:
            raise ParameterError(given[0], "given with --inputs-from",
                                 "manoeuvre, payload and time step come from the reference run",
                                 "command line")
        reference_run, man = read_run_csv(inputs_from)
        t = reference_run["time"].values
        step = float(t[1] - t[0])
    else:
        man = build_manoeuvre(manoeuvre or "ninety-degree-turn", steer_rad, speed_kmh, duration,
                              parse_assignments(param, "--param"))
        step = DEFAULT_DT if dt is None else dt
        man.time_grid(step)  # a bad dt is an error before any run
        man = resolve_for(model, man, p, step, overrides)
    if model == "reference":
        run = simulate_reference(p, man, step, overrides)
    else:
        run = simulate_abstract_cli(p, man, step, overrides, reference_run)
    write_run_csv(run, out, man)
    msg = f"wrote {out} ({run.sizes['time']} steps, model {model})"
    if bool(run["failed"].any()):
        msg += f" - sample failed: {run['failure_reason'].values[0]}"
    stdout_console().print(msg, markup=False, highlight=False)
    warn_outside_validity(run)


def warn_outside_validity(run) -> None:
    """One warning line on stderr per validity condition a run met, with its time (the run is kept)."""
    if "validity_reason" not in run:
        return
    from bayesval.vehicles.reference.validity import reason_lines

    for reason in run["validity_reason"].values:
        for line in reason_lines(reason):
            print_warning(f"{run.attrs.get('model', '')} run outside the model's validity envelope: {line}")
