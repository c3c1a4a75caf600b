"""What a calibration estimates and from which reference runs (``[calibration]`` of a study, and the
command line): the parameters (single, or tied groups such as ``Ccy21=Ccy22=Ccy23`` that share one
value), their priors, the calibration manoeuvres, the points of the uncertain parameters the reference
runs at, and the time series compared.

Defaults (``docs/calibration.md``): the five cornering coefficients Ccy and their five load
sensitivities k; a step steer and a slowly increasing steer (ramp) at the study speed, with the
validation manoeuvre's steering amplitude; the uncertain parameters at their 0, 0.5 and 1 quantiles
(zero, half and full payload for U(0, 1)); priors log-normal (s = 1, median = the ``[vehicle]``
value) for positive parameters and normal (sd 0.5 about the ``[vehicle]`` value) for the k.
Every bad entry is a :class:`ParameterError` naming the field and its value (with the study file's
line where it comes from there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from bayesval.campaign.config import BUILTIN_ABSTRACT, DistributionSpec, Study
from bayesval.errors import ParameterError
from bayesval.manoeuvres import ConstantSteer, Manoeuvre, StepSteer, make_manoeuvre
from bayesval.vehicles.params import CORNERING, LOAD_SENSITIVITY, AbstractParams
from bayesval.vehicles.single_track import OUTPUTS

#: parameters estimated when neither the study nor the command line names any (issue: "the five Ccy and
#: the five k")
DEFAULT_PARAMS: tuple[str, ...] = CORNERING + LOAD_SENSITIVITY
#: steering amplitude [rad] of the default calibration manoeuvres when the validation manoeuvre has none
DEFAULT_AMPLITUDE = 0.05
#: prior sd of a load sensitivity k about its ``[vehicle]`` value, and log-sd of a positive parameter
PRIOR_SD_K = 0.5
PRIOR_LOG_SD = 1.0
SOURCE = "command line"

_FIELDS = tuple(f.name for f in fields(AbstractParams))


@dataclass(frozen=True)
class Parameter:
    """One estimated quantity: ``members`` are the abstract-model parameters it sets (one, or a tied
    group sharing the value), ``prior`` a frozen ``scipy.stats`` distribution of that value,
    ``positive`` whether it is sampled as log θ (all but the load sensitivities k), ``start`` the
    ``[vehicle]`` value (mean over a group)."""

    label: str
    members: tuple[str, ...]
    prior: Any
    prior_text: str
    positive: bool
    start: float


@dataclass(frozen=True)
class CalibrationManoeuvre:
    """A calibration manoeuvre and the label it is reported under."""

    label: str
    manoeuvre: Manoeuvre


@dataclass(frozen=True)
class Design:
    """Everything :func:`bayesval.calibration.calibrate` needs besides the study."""

    parameters: tuple[Parameter, ...]
    manoeuvres: tuple[CalibrationManoeuvre, ...]
    levels: tuple[float, ...]
    points: dict[str, np.ndarray]
    channels: tuple[str, ...]
    interval: float
    draws: int
    walkers: int
    burn: int
    max_rhat: float
    seed: int

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(p.label for p in self.parameters)

    @property
    def n_points(self) -> int:
        return len(self.levels)


# ------------------------------------------------------------------------------------------- params
def _parameters(study: Study, entries: list[str], from_cli: bool) -> list[tuple[str, tuple[str, ...]]]:
    """(label, members) per entry; ``NAME`` or ``NAME=NAME=...`` (a tied group)."""
    out, seen = [], {}
    for i, entry in enumerate(entries):
        where = ("calibration", "params", i)

        def fail(value: object, reason: str, where=where) -> ParameterError:
            if from_cli:
                return ParameterError("--params", value, reason, SOURCE)
            return study.error(where, value, reason)

        members = tuple(m.strip() for m in str(entry).split("="))
        for m in members:
            if m not in _FIELDS:
                raise fail(m, f"not a parameter of the abstract model; known: {list(_FIELDS)}")
            if m in seen:
                raise fail(m, f"named twice (also in {seen[m]!r})")
            if m in study.spec.uncertain:
                raise fail(m, "is an uncertain parameter of the study (sampled per run); it cannot be "
                              "calibrated as well")
            seen[m] = entry
        if len({m in LOAD_SENSITIVITY for m in members}) > 1:
            raise fail(entry, "a tied group cannot mix load sensitivities k with positive parameters")
        out.append(("=".join(members), members))
    return out


def _prior(study: Study, label: str, members: tuple[str, ...], start: float,
           spec: DistributionSpec | None) -> tuple[Any, str]:
    signed = members[0] in LOAD_SENSITIVITY
    if spec is None:
        spec = (DistributionSpec(distribution="norm", loc=start, scale=PRIOR_SD_K) if signed else
                DistributionSpec(distribution="lognorm", args=[PRIOR_LOG_SD], scale=start))
        where = None
    else:
        where = ("calibration", "priors", label)
    text = (f"{spec.distribution}({', '.join(f'{a:g}' for a in spec.args)}"
            f"{', ' if spec.args else ''}loc={spec.loc:g}, scale={spec.scale:g})")
    try:
        frozen = spec.frozen()
        ok = math.isfinite(float(frozen.median())) and math.isfinite(float(frozen.std()))
        density = float(frozen.logpdf(start))
    except Exception as exc:  # scipy raises various errors on bad shape arguments
        raise study.error(where or ("calibration", "priors"), text, f"invalid prior: {exc}") from None
    if not ok:
        raise study.error(where or ("calibration", "priors"), text,
                          f"invalid arguments for scipy.stats.{spec.distribution} (no finite median and sd)")
    if not math.isfinite(density):
        raise study.error(where or ("calibration", "priors"), text,
                          f"gives zero density at the [vehicle] value {label} = {start:g}, where the fit "
                          "starts")
    return frozen, text


# ---------------------------------------------------------------------------------------- manoeuvres
def default_manoeuvres(study: Study) -> tuple[CalibrationManoeuvre, ...]:
    """A step steer (6 s) and a slow ramp (smooth rise over 8 s, 10 s) at the study speed, with the
    validation manoeuvre's steering amplitude (``DEFAULT_AMPLITUDE`` if it has none)."""
    man = study.manoeuvre
    amplitude = getattr(man, "amplitude", None)
    if not isinstance(amplitude, float | int) or not math.isfinite(amplitude) or amplitude == 0:
        amplitude = DEFAULT_AMPLITUDE
    speed = float(man.speed)
    return (CalibrationManoeuvre("step-steer", StepSteer(amplitude=float(amplitude), t_step=1.0, rise=0.2,
                                                         duration=6.0, speed=speed)),
            CalibrationManoeuvre("ramp-steer", ConstantSteer(amplitude=float(amplitude), t_start=1.0,
                                                             ramp=8.0, duration=10.0, speed=speed)))


def _study_manoeuvres(study: Study) -> list[CalibrationManoeuvre]:
    out, labels = [], set()
    for i, entry in enumerate(study.spec.calibration.manoeuvres):
        fields_ = dict(entry)
        label = str(fields_.pop("label", fields_.get("name", "")))
        name = str(fields_.pop("name", ""))
        fields_.setdefault("speed", float(study.manoeuvre.speed))
        try:
            man = make_manoeuvre(name, **fields_)
        except ParameterError as exc:
            key = "name" if exc.field == "manoeuvre" else exc.field
            raise study.error(("calibration", "manoeuvres", i, key), exc.value, exc.reason) from None
        except TypeError as exc:  # an unknown field of the manoeuvre dataclass
            bad = next((k for k in fields_ if f"'{k}'" in str(exc)), "?")
            raise study.error(("calibration", "manoeuvres", i, bad), fields_.get(bad),
                              f"unknown field of manoeuvre {name!r}") from None
        if label in labels:
            label = f"{label}#{i + 1}"
        labels.add(label)
        out.append(CalibrationManoeuvre(label, man))
    return out


def _manoeuvres(study: Study, selected: list[str] | None) -> tuple[CalibrationManoeuvre, ...]:
    own = _study_manoeuvres(study)
    available = {m.label: m for m in (*default_manoeuvres(study), *own)}
    if selected:
        unknown = [s for s in selected if s not in available]
        if unknown:
            raise ParameterError("--manoeuvres", unknown[0],
                                 f"not a calibration manoeuvre; available: {sorted(available)}", SOURCE)
        chosen = [available[s] for s in selected]
    else:
        chosen = own or list(default_manoeuvres(study))
    for k, cm in enumerate(chosen):
        where = ("--manoeuvres", cm.label) if selected else None
        if cm.manoeuvre == study.manoeuvre:
            reason = "is the validation manoeuvre; calibrate on other manoeuvres"
            if where:
                raise ParameterError(*where, reason, SOURCE)
            raise study.error(("calibration", "manoeuvres", k), cm.label, reason)
        try:
            cm.manoeuvre.time_grid(study.spec.dt)
        except ParameterError as exc:
            raise study.error(("calibration", "manoeuvres", k), cm.label,
                              f"{exc.reason} (the study's dt = {study.spec.dt:g} s)") from None
    return tuple(chosen)


# ------------------------------------------------------------------------------------------- points
def design_points(study: Study, levels: tuple[float, ...]) -> dict[str, np.ndarray]:
    """Values of every uncertain parameter at the quantile ``levels`` of its distribution (where the
    0 or 1 quantile is infinite, the 0.01 or 0.99 quantile)."""
    q = np.asarray(levels, dtype=float)
    out = {}
    for name, dist in study.spec.uncertain.items():
        frozen = dist.frozen()
        values = np.asarray(frozen.ppf(q), dtype=float)
        inner = np.asarray(frozen.ppf(np.clip(q, 0.01, 0.99)), dtype=float)
        out[name] = np.where(np.isfinite(values), values, inner)
    return out


# ------------------------------------------------------------------------------------------- design
def make_design(study: Study, *, params: list[str] | None = None, manoeuvres: list[str] | None = None,
                draws: int | None = None, seed: int | None = None) -> Design:
    """The calibration design of ``study`` (``[calibration]``), with the command line's ``params``
    (entries ``NAME`` or ``NAME=NAME...``), ``manoeuvres`` (labels), ``draws`` and ``seed`` in place
    of the study's where given."""
    if study.spec.abstract.model != BUILTIN_ABSTRACT:
        raise study.error(("abstract", "model"), study.spec.abstract.model,
                          "bayesval calibrate estimates the built-in single-track model's parameters; "
                          "calibrate your own abstract model yourself and give its values in "
                          "[abstract.params]")
    spec = study.spec.calibration
    base = study.abstract_params().as_dict()
    entries = list(params) if params else (list(spec.params) or list(DEFAULT_PARAMS))
    parsed = _parameters(study, entries, from_cli=bool(params))
    labels = {label for label, _ in parsed}
    for key in spec.priors:
        if key not in labels and key not in _FIELDS:
            raise study.error(("calibration", "priors", key), key,
                              f"not a calibrated parameter; calibrated: {sorted(labels)}")
    parameters = []
    for label, members in parsed:
        start = float(np.mean([base[m] for m in members]))
        prior, text = _prior(study, label, members, start, spec.priors.get(label))
        parameters.append(Parameter(label, members, prior, text, members[0] not in LOAD_SENSITIVITY, start))
    for i, channel in enumerate(spec.channels):
        if channel not in OUTPUTS:
            raise study.error(("calibration", "channels", i), channel,
                              f"not an output of the abstract model; choose from {list(OUTPUTS)}")
    if draws is not None and (int(draws) != draws or draws < 1):
        raise ParameterError("--samples", draws, "must be an integer >= 1", SOURCE)
    levels = tuple(float(q) for q in spec.levels)
    return Design(parameters=tuple(parameters), manoeuvres=_manoeuvres(study, manoeuvres), levels=levels,
                  points=design_points(study, levels), channels=tuple(spec.channels), interval=spec.interval,
                  draws=int(draws if draws is not None else spec.draws), walkers=spec.walkers,
                  burn=spec.burn, max_rhat=spec.max_rhat, seed=int(study.spec.seed if seed is None else seed))
