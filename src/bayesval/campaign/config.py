"""Study configuration: a TOML file validated with pydantic (thesis §4.2, §5.2, Tables 5.1, 5.2, 5.4).

A study names the vehicle (abstract-model parameters, Table 5.1), the reference model and its parameters,
the manoeuvre, the test cases (overrides of abstract-model parameters, Table 5.2), the uncertain parameters
with their distributions (any ``scipy.stats`` distribution by name), the number of Monte Carlo samples,
the seed, and the metrics with their limits ε (Table 5.4). See ``docs/campaign.md`` for the schema.

Every error raised while loading is a :class:`StudyConfigError` (a :class:`ParameterError`) naming the
dotted key, the file and the line, e.g. ``uncertain.payload_fraction.distribution = 'unifrom'
(in study.toml, line 41): unknown scipy.stats distribution``.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.resources
import math
import re
import tomllib
from functools import cached_property
from pathlib import Path
from typing import Any, Literal

import numpy as np
import scipy.stats
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from bayesval.errors import ParameterError
from bayesval.manoeuvres import Manoeuvre, make_manoeuvre
from bayesval.vehicles.outline import BodyOutline
from bayesval.vehicles.params import AbstractParams

#: the study shipped with the package and used when no file is given (§5.2: the 90° turn, TC1–TC3).
DEFAULT_STUDY = "thesis_90deg_turn.toml"
#: the packaged study of ``bayesval demo``: the same turn, its abstract model calibrated first (TC1), with
#: Table 5.2's relations to the calibrated model (TC2, TC3) and the literal Table 5.1 values beside them.
CALIBRATED_STUDY = "calibrated_90deg_turn.toml"

#: name of the built-in open reference model in ``[reference] model``.
BUILTIN_REFERENCE = "builtin"

#: ``[reference] model`` of a reference given as a Functional Mock-up Unit (:mod:`bayesval.campaign.fmu`).
FMU_REFERENCE = "fmu"
#: ``[reference] model`` of recorded runs (an index table of run files, :mod:`bayesval.campaign.recorded`).
RECORDED_REFERENCE = "recorded"
#: ``[reference] model`` of measured runs: a table of measured metric values
#: (:mod:`bayesval.campaign.measured`); the abstract model's campaign is driven by the built-in reference
MEASURED_REFERENCE = "measured"

#: ``[abstract] model`` of the built-in single-track model (:mod:`bayesval.campaign.abstract`).
BUILTIN_ABSTRACT = "builtin"
#: ``[abstract] model`` of an abstract model given as an FMU (:mod:`bayesval.campaign.fmu`).
FMU_ABSTRACT = "fmu"

#: most Monte Carlo samples of a study (the thesis uses 1000; the campaign plans all of them at once)
MAX_SAMPLES = 10_000_000


class StudyConfigError(ParameterError):
    """A study file is invalid; ``field`` is the dotted key, ``source`` is ``"FILE, line N"``."""

    def __init__(self, field: str, value: object, reason: str, file: str, line: int | None) -> None:
        self.file = file
        self.line = line
        super().__init__(field, value, reason, f"{file}, line {line}" if line else file)

    def __reduce__(self):
        return (type(self), (self.field, self.value, self.reason, self.file, self.line))


# --------------------------------------------------------------------------------------------- schema
class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class DistributionSpec(_Strict):
    """An uncertain parameter's distribution: ``scipy.stats.<distribution>(*args, loc=, scale=)``."""

    distribution: str
    args: list[float] = Field(default_factory=list)
    loc: float = 0.0
    scale: float = Field(default=1.0, gt=0)

    @field_validator("distribution")
    @classmethod
    def _known(cls, name: str) -> str:
        dist = getattr(scipy.stats, name, None)
        if not isinstance(dist, scipy.stats.rv_continuous | scipy.stats.rv_discrete):
            raise ValueError("unknown scipy.stats distribution (e.g. 'uniform', 'norm', 'truncnorm', 'beta')")
        return name

    def frozen(self) -> Any:
        """The frozen ``scipy.stats`` distribution."""
        return getattr(scipy.stats, self.distribution)(*self.args, loc=self.loc, scale=self.scale)

    def __str__(self) -> str:
        """As it is called, e.g. ``uniform(loc=0.5, scale=1)``."""
        args = [f"{a:g}" for a in self.args] + [f"loc={self.loc:g}", f"scale={self.scale:g}"]
        return f"{self.distribution}({', '.join(args)})"


class TestCaseSpec(_Strict):
    """One test case: a name and changes of the study's abstract-model parameters (Table 5.2):
    ``overrides`` (absolute values) and/or ``factors`` (multiples of the ``[vehicle]`` value, e.g. of a
    calibrated Ccy11: ``factors = { Ccy11 = 2.0 }``); with neither it is the ``[vehicle]`` model itself."""

    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_.\-]+$")
    description: str = ""
    overrides: dict[str, float] = Field(default_factory=dict)
    factors: dict[str, float] = Field(default_factory=dict)


class MetricSpec(_Strict):
    """A metric to compare, its limit ε as a fraction (Table 5.4: 6 % → 0.06) and, optionally, the
    functional of d its decision is made on (``[analysis] functional`` when not given)."""

    epsilon: float = Field(gt=0, le=1)
    functional: str | None = None


class ManoeuvreSpec(_Strict):
    """One manoeuvre of a multi-manoeuvre study (``[[manoeuvres]]``): the manoeuvre ``name``
    (:data:`bayesval.manoeuvres.MANOEUVRES`), an optional ``label`` (default: the name; it prefixes the
    metric keys, ``<label>/<metric>``, and must be unique), its ``parameters`` (fields of the manoeuvre)
    and its ``metrics`` with their ε, as in ``[metrics]``."""

    name: str = Field(min_length=1)
    label: str | None = Field(default=None, min_length=1, pattern=r"^[A-Za-z0-9_.\-]+$")
    parameters: dict[str, float | str] = Field(default_factory=dict)
    metrics: dict[str, MetricSpec] = Field(min_length=1)

    @property
    def key(self) -> str:
        return self.label or self.name


class AnalysisSpec(_Strict):
    """How the study decides (checked by :class:`bayesval.study.AnalysisOptions`, which names the line).

    ``functional``: the functional of d each metric's decision is made on (``coverage``, ``mean``,
    ``median``, ``quantile:q``, ``location``); ``coverage``: c of H0: P(d ≤ ε) ≥ c; ``family``: the
    inference that decides (``none``: family-free Bayesian bootstrap, ``auto``: averaged over the
    best-ranked families, or a scipy.stats family name); ``rule = "thesis"`` makes the thesis's test on
    the chosen family's location parameter decide, with the thesis's priors; ``priors`` the nuisance
    priors of the family-based tests (``default`` or ``thesis``, Eq. 5.2/5.3); ``prior_sensitivity``: the
    thesis's log10 B01 and κ also under other priors of θ and the nuisance
    (:mod:`bayesval.hypothesis.prior_sensitivity`)."""

    functional: str = "coverage"
    coverage: float = 0.95
    family: str = "none"
    rule: str = "functional"
    priors: str = "default"
    top_families: int = 5
    prior_sensitivity: bool = False


class FmuParameterSpec(_Strict):
    """``[reference.parameters] NAME = { name = "payload_mass", scale = 24000.0, offset = 0.0 }``: the
    FMU start value of an uncertain parameter, ``scale · value + offset`` (default: same name, 1, 0)."""

    name: str | None = None
    scale: float = 1.0
    offset: float = 0.0


class FmuVariableSpec(_Strict):
    """``{ name = "...", unit = "..." }``: the FMU variable of a bayesval input or output and its unit
    (default: the bayesval name, the unit the FMU declares, else bayesval's SI unit)."""

    name: str | None = None
    unit: str | None = None


class ChannelSpec(_Strict):
    """Where a recorded run keeps one bayesval variable: the channel ``name`` in the run file and its
    ``unit`` (a pint unit, e.g. ``deg/s``, ``km/h``, ``kN``, ``g``; empty: the variable's SI unit)."""

    name: str = Field(min_length=1)
    unit: str = ""


class ReferenceSpec(_Strict):
    """``model = "builtin"`` (the open reference model), ``"package.module:Class"`` /
    ``"path/to/file.py:Class"`` (a user class, resolved relative to the study file) or ``"recorded"``
    (recorded runs: ``index``, a CSV table of run files relative to the study file, and ``channels``,
    each bayesval variable's channel and unit, the time channel under ``t``; see
    :mod:`bayesval.campaign.recorded`); ``params`` are overrides of ``ReferenceParams`` (builtin) or
    keyword arguments of the user class."""

    model: str = BUILTIN_REFERENCE
    params: dict[str, float | int | bool | str] = Field(default_factory=dict)
    # model = "fmu" (docs/references.md): the FMU file (relative to the study file), the maps from
    # uncertain parameters to start values, from bayesval's drive inputs (steer, vx_target) and
    # variables to FMU variables, and the communication step [s] (default: the study's dt);
    # ``params`` are then fixed start values of FMU parameters by FMU name
    path: str | None = None
    parameters: dict[str, FmuParameterSpec] = Field(default_factory=dict)
    inputs: dict[Literal["steer", "vx_target"], FmuVariableSpec] = Field(default_factory=dict)
    outputs: dict[str, FmuVariableSpec] = Field(default_factory=dict)
    step: float | None = Field(default=None, gt=0)
    index: str | None = Field(default=None, min_length=1)
    channels: dict[str, ChannelSpec] = Field(default_factory=dict)
    # model = "measured": the CSV table of measured metric values per run, relative to the study file
    runs: str | None = Field(default=None, min_length=1)

    @field_validator("model")
    @classmethod
    def _shape(cls, spec: str) -> str:
        models = (BUILTIN_REFERENCE, FMU_REFERENCE, RECORDED_REFERENCE, MEASURED_REFERENCE)
        if spec not in models and not re.fullmatch(r".+:[A-Za-z_][A-Za-z0-9_]*", spec):
            raise ValueError(f"expected {BUILTIN_REFERENCE!r}, {FMU_REFERENCE!r}, {RECORDED_REFERENCE!r}, "
                             f"{MEASURED_REFERENCE!r} or 'module:Class'")
        return spec


class AbstractSpec(_Strict):
    """``[abstract]``: the abstract model under validation. ``model = "builtin"`` (the single-track
    model, parameters in ``[vehicle]``) or a user class ``"package.module:Class"`` /
    ``"path/to/file.py:Class"`` (relative to the study file) whose keyword arguments are ``params``
    and which test cases override (:mod:`bayesval.campaign.abstract`)."""

    model: str = BUILTIN_ABSTRACT
    params: dict[str, float | int | bool | str] = Field(default_factory=dict)
    # model = "fmu" (docs/references.md): as [reference] of an FMU; the drive inputs are the
    # reference run's (steer, vx1, fz_11 … fz_23 as FMU inputs; m_add1, m_add2 as FMU parameters),
    # ``params`` are fixed start values of FMU parameters, and test cases change them
    path: str | None = None
    parameters: dict[str, FmuParameterSpec] = Field(default_factory=dict)
    inputs: dict[str, FmuVariableSpec] = Field(default_factory=dict)
    outputs: dict[str, FmuVariableSpec] = Field(default_factory=dict)
    step: float | None = Field(default=None, gt=0)

    @field_validator("model")
    @classmethod
    def _shape(cls, spec: str) -> str:
        kinds = (BUILTIN_ABSTRACT, FMU_ABSTRACT)
        if spec not in kinds and not re.fullmatch(r".+:[A-Za-z_][A-Za-z0-9_]*", spec):
            raise ValueError(f"expected {BUILTIN_ABSTRACT!r}, {FMU_ABSTRACT!r}, 'module:Class' or "
                             "'file.py:Class'")
        return spec


class DifferencesSpec(_Strict):
    """Guards of the relative difference d = |x_A − x_I| / |x_I| (Eq. 4.1): where
    |x_I| ≤ ``zero_tolerance`` the study either stops with an error naming metric and sample
    (``on_zero = "error"``) or falls back to the absolute difference |x_A − x_I|, flagged and counted
    (``on_zero = "absolute"``). Samples whose reference run left its model's validity envelope
    (wheel lift, rollover, tyre saturation on every axle of a unit, jack-knife) are flagged and
    excluded from d (``outside_validity = "exclude"``) or flagged and kept (``"keep"``)."""

    zero_tolerance: float = Field(default=1e-9, ge=0)
    on_zero: Literal["error", "absolute"] = "error"
    outside_validity: Literal["exclude", "keep"] = "exclude"


class TimeseriesSpec(_Strict):
    """Which full time series are stored: ``samples = "auto"`` (the ``spread`` samples nearest to evenly
    spaced quantiles of the first uncertain parameter), ``"all"``, ``"none"`` or a list of sample indices.
    The deterministic ``nominal`` run (uncertain parameters at the given values, others at their
    distribution's median; the thesis plots p = 0) is always stored."""

    samples: Literal["auto", "all", "none"] | list[int] = "auto"
    spread: int = Field(default=5, ge=0, le=1000)
    nominal: dict[str, float] = Field(default_factory=dict)


class CalibrationSpec(_Strict):
    """``[calibration]``: what ``bayesval calibrate`` estimates, from which reference runs, and how
    (``docs/calibration.md``; names and manoeuvres are checked by :mod:`bayesval.calibration`).

    ``params``: abstract-model parameters to estimate (empty: the five Ccy and the five k);
    ``manoeuvres``: calibration manoeuvres, each ``{ name = "step-steer", amplitude = 0.07, ... }``
    (empty: a step steer and a slow ramp at the study speed); ``levels``: quantile levels of the
    uncertain distributions at which the reference runs (0 and 1: the ends of the range);
    ``priors``: ``scipy.stats`` priors by parameter name (default: broad, positive); ``channels``: the
    time series compared; ``interval`` [s]: spacing of the compared points; ``draws``, ``walkers``,
    ``burn``: ensemble MCMC draws (total, after burn-in), walkers (0: automatic) and burn-in steps;
    ``max_rhat``: convergence limit."""

    params: list[str] = Field(default_factory=list)
    manoeuvres: list[dict[str, float | str]] = Field(default_factory=list)
    levels: list[float] = Field(default_factory=lambda: [0.0, 0.5, 1.0], min_length=1)
    priors: dict[str, DistributionSpec] = Field(default_factory=dict)
    channels: list[str] = Field(
        default_factory=lambda: ["yaw_rate1", "yaw_rate2", "ay1", "ay2", "articulation"], min_length=1)
    interval: float = Field(default=0.5, gt=0)
    draws: int = Field(default=8000, gt=0)
    walkers: int = Field(default=0, ge=0)
    burn: int = Field(default=40, ge=0)
    max_rhat: float = Field(default=1.01, gt=1)

    @field_validator("levels")
    @classmethod
    def _unit_interval(cls, levels: list[float]) -> list[float]:
        bad = [q for q in levels if not 0.0 <= q <= 1.0]
        if bad:
            raise ValueError(f"quantile levels must lie in [0, 1]; got {bad[0]}")
        return levels


class StudySpec(_Strict):
    """The whole study file."""

    name: str = Field(min_length=1)
    description: str = ""
    samples: int = Field(default=1000, gt=0, le=MAX_SAMPLES)
    seed: int = Field(ge=0)
    dt: float = Field(default=0.01, gt=0)
    chunk_size: int = Field(default=100, gt=0)
    vehicle: dict[str, float] = Field(default_factory=dict)
    # the body outline the PBS low-speed metrics trace, overrides of BodyOutline (both models' runs)
    outline: dict[str, float] = Field(default_factory=dict)
    reference: ReferenceSpec = Field(default_factory=ReferenceSpec)
    abstract: AbstractSpec = Field(default_factory=AbstractSpec)
    manoeuvre: dict[str, float | str] = Field(default_factory=lambda: {"name": "ninety-degree-turn"})
    # several manoeuvres per sample (ManoeuvreSpec), instead of [manoeuvre] and [metrics]
    manoeuvres: list[ManoeuvreSpec] = Field(default_factory=list)
    test_cases: list[TestCaseSpec] = Field(min_length=1)
    uncertain: dict[str, DistributionSpec] = Field(min_length=1)
    metrics: dict[str, MetricSpec] = Field(default_factory=dict)
    differences: DifferencesSpec = Field(default_factory=DifferencesSpec)
    timeseries: TimeseriesSpec = Field(default_factory=TimeseriesSpec)
    analysis: AnalysisSpec = Field(default_factory=AnalysisSpec)
    calibration: CalibrationSpec = Field(default_factory=CalibrationSpec)


# --------------------------------------------------------------------------------------- the study
def _scaled(base: AbstractParams, factors: dict[str, float], source: str | None = None) -> AbstractParams:
    """``base`` with each parameter in ``factors`` multiplied by its factor (a test case's ``factors``)."""
    known = base.as_dict()
    for name, value in factors.items():
        if name not in known:
            raise ParameterError(name, value, f"unknown parameter; known: {sorted(known)}", source)
    return base.with_overrides(source=source, **{k: known[k] * f for k, f in factors.items()})


class Study:
    """A validated study: the parsed spec plus the objects built from it (parameters, manoeuvre).

    Picklable (it travels to Dask workers). ``source`` is the file it came from (for messages);
    ``base_dir`` resolves relative ``file.py:Class`` reference specs.
    """

    def __init__(
        self,
        spec: StudySpec,
        source: str = "<study>",
        base_dir: Path | None = None,
        lines: dict[tuple, int] | None = None,
    ) -> None:
        self.spec = spec
        self.source = source
        self.base_dir = base_dir
        self._lines = lines or {}
        self._check()
        self._check_recorded()
        self._check_measured()

    # -- error helpers
    def error(self, path: tuple, value: object, reason: str) -> StudyConfigError:
        """A :class:`StudyConfigError` for the dotted key ``path``, with its line in the file."""
        return StudyConfigError(_dotted(path), value, reason, self.source, _line_of(self._lines, path))

    def _check(self) -> None:
        s = self.spec
        try:
            base = AbstractParams().with_overrides(**s.vehicle)
        except ParameterError as exc:
            raise self.error(("vehicle", exc.field), exc.value, exc.reason) from None
        try:
            BodyOutline().with_overrides(**s.outline)
        except ParameterError as exc:
            raise self.error(("outline", exc.field), exc.value, exc.reason) from None
        names = set()
        for i, tc in enumerate(s.test_cases):
            if tc.name in names:
                raise self.error(("test_cases", i, "name"), tc.name, "duplicate test-case name")
            names.add(tc.name)
            both = sorted(set(tc.overrides) & set(tc.factors))
            if both:
                raise self.error(("test_cases", i, "factors", both[0]), tc.factors[both[0]],
                                 "also given in overrides; give a parameter one or the other")
            if s.abstract.model != BUILTIN_ABSTRACT:  # a user class's keywords: checked by the class
                continue
            try:
                base.with_overrides(**tc.overrides)
            except ParameterError as exc:
                raise self.error(("test_cases", i, "overrides", exc.field), exc.value, exc.reason) from None
            try:
                _scaled(base, tc.factors)
            except ParameterError as exc:
                raise self.error(("test_cases", i, "factors", exc.field), exc.value, exc.reason) from None
        self._check_manoeuvres()
        for name, dist in s.uncertain.items():
            try:
                frozen = dist.frozen()
                ok = math.isfinite(float(frozen.mean())) or math.isfinite(float(frozen.median()))
            except Exception as exc:  # scipy raises various errors on bad shape arguments
                raise self.error(
                    ("uncertain", name, "args"), dist.args, f"invalid for {dist.distribution}: {exc}"
                ) from None
            if not ok:
                raise self.error(
                    ("uncertain", name, "args"),
                    dist.args,
                    f"invalid arguments for scipy.stats.{dist.distribution}",
                )
        for name in s.timeseries.nominal:
            if name not in s.uncertain:
                raise self.error(
                    ("timeseries", "nominal", name),
                    s.timeseries.nominal[name],
                    f"not an uncertain parameter; uncertain: {sorted(s.uncertain)}",
                )
        if isinstance(s.timeseries.samples, list):
            for i, k in enumerate(s.timeseries.samples):
                if not 0 <= k < s.samples:
                    raise self.error(
                        ("timeseries", "samples", i), k, f"sample index outside 0..{s.samples - 1}"
                    )
        self._check_metrics()
        if s.reference.model == FMU_REFERENCE:   # the FMU's model description against the maps
            from bayesval.campaign.fmu import fmu_setup

            self._check_metric_variables(set(fmu_setup(self).outputs), "the FMU has no output mapped to")
        elif s.reference.model == RECORDED_REFERENCE:
            self._check_metric_variables(set(s.reference.channels), "[reference.channels] maps no channel to")
        self._check_abstract()

    def _check_metric_variables(self, variables: set[str], lacking: str) -> None:
        """Every metric of the study has the optional run variables it needs
        (:data:`bayesval.metrics.REQUIRES`) among the reference's ``variables``; ``lacking`` starts the
        reason of the error, which names the metric."""
        from bayesval.metrics import missing_variables

        blocks = ([(("manoeuvres", i, "metrics"), m.metrics) for i, m in enumerate(self.spec.manoeuvres)]
                  or [(("metrics",), self.spec.metrics)])
        for path, metrics in blocks:
            for key, needs in missing_variables(metrics, variables).items():
                raise self.error((*path, key), key, f"needs the run variable(s) {list(needs)}, but "
                                 f"{lacking} {needs[0]!r}")

    def _check_abstract(self) -> None:
        """A user abstract model is loaded and built for every test case (its keywords, the protocol);
        the built-in one takes no ``[abstract.params]`` (its parameters are ``[vehicle]``)."""
        spec = self.spec.abstract
        if spec.model != FMU_ABSTRACT:
            for key in ("path", "parameters", "inputs", "outputs", "step"):
                if key in spec.model_fields_set:
                    raise self.error(("abstract", key), getattr(spec, key),
                                     f"only for model = {FMU_ABSTRACT!r} (an abstract model given as an FMU)")
        if spec.model == BUILTIN_ABSTRACT:
            if spec.params:
                key = next(iter(spec.params))
                raise self.error(("abstract", "params", key), spec.params[key],
                                 "only for a user abstract model; the built-in model's parameters are "
                                 "set in [vehicle]")
            return
        from bayesval.campaign.abstract import make_abstract_models

        make_abstract_models(self)

    def _check_recorded(self) -> None:
        """Recorded runs: the index is read and checked, and the samples are its rows (``samples``
        defaults to their number and may not exceed it); other kinds take no index or channels."""
        ref = self.spec.reference
        if ref.model != RECORDED_REFERENCE:
            for key in ("index", "channels"):
                if key in ref.model_fields_set:
                    raise self.error(("reference", key), getattr(ref, key),
                                     f"only for model = {RECORDED_REFERENCE!r} (recorded runs)")
            return
        from bayesval.campaign.recorded import channel_map, read_index

        channel_map(self)
        self.recorded_index = read_index(self)
        n = self.recorded_index.n_runs
        if "samples" not in self.spec.model_fields_set:
            self.spec = self.spec.model_copy(update={"samples": n})
        elif self.spec.samples > n:
            raise self.error(("samples",), self.spec.samples,
                             f"the index {self.recorded_index.path.name} lists {n} recorded runs; the "
                             f"samples are its rows: ask for at most {n} (or leave samples out)")

    def _check_measured(self) -> None:
        """Measured runs: the table is read and checked (:func:`bayesval.campaign.measured.read_measured`);
        other kinds take no ``runs``."""
        ref = self.spec.reference
        if ref.model != MEASURED_REFERENCE:
            if "runs" in ref.model_fields_set:
                raise self.error(("reference", "runs"), ref.runs,
                                 f"only for model = {MEASURED_REFERENCE!r} (measured runs)")
            return
        from bayesval.campaign.measured import read_measured

        if ref.runs is None:
            raise self.error(("reference", "runs"), None, "measured runs need a table (runs = \"runs.csv\", "
                             "relative to the study file: a row per run, a column per metric)")
        path = Path(ref.runs)
        if not path.is_absolute() and self.base_dir is not None:
            path = self.base_dir / path
        if not path.is_file():
            raise self.error(("reference", "runs"), ref.runs, f"no such table of measured runs {path}")
        self.measured_runs = read_measured(path, self.metric_keys, tuple(self.spec.uncertain))

    def _check_manoeuvres(self) -> None:
        """One manoeuvre (``[manoeuvre]``, ``[metrics]``) or several (``[[manoeuvres]]``), each buildable."""
        s = self.spec
        if not s.manoeuvres:
            if not s.metrics:
                raise self.error(("metrics",), None, "required key is missing")
            _ = self.manoeuvre
            return
        for key in ("manoeuvre", "metrics"):
            if key in s.model_fields_set:
                raise self.error((key,), key, "give either [manoeuvre] and [metrics] or [[manoeuvres]], "
                                 "each with its own metrics")
        seen = set()
        for i, m in enumerate(s.manoeuvres):
            if m.key in seen:
                raise self.error(("manoeuvres", i, "label" if m.label else "name"), m.key,
                                 "two manoeuvres of the study have this label; give each a unique `label`")
            seen.add(m.key)
        _ = self.manoeuvre_runs

    def _check_metrics(self) -> None:
        try:
            from bayesval import metrics as metrics_module
        except ImportError:  # metrics module not installed: checked when the campaign runs
            return
        known = metrics_module.ALL_KEYS
        blocks = ([(("manoeuvres", i, "metrics"), m.metrics) for i, m in enumerate(self.spec.manoeuvres)]
                  or [(("metrics",), self.spec.metrics)])
        for path, metrics in blocks:
            for key in metrics:
                if known and key not in known:
                    raise self.error((*path, key), key, f"unknown metric; known: {list(known)}")

    # -- derived objects
    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def n_samples(self) -> int:
        return self.spec.samples

    @property
    def metric_specs(self) -> dict[str, MetricSpec]:
        """Every compared metric by its key: ``[metrics]``'s keys, or ``<label>/<metric>`` for each
        manoeuvre of ``[[manoeuvres]]``, in the file's order."""
        if not self.spec.manoeuvres:
            return dict(self.spec.metrics)
        return {f"{m.key}/{k}": spec for m in self.spec.manoeuvres for k, spec in m.metrics.items()}

    @property
    def metric_keys(self) -> tuple[str, ...]:
        return tuple(self.metric_specs)

    @property
    def epsilon(self) -> dict[str, float]:
        """Limits ε_x as fractions, by metric key (Table 5.4)."""
        return {k: m.epsilon for k, m in self.metric_specs.items()}

    @property
    def test_case_names(self) -> tuple[str, ...]:
        return tuple(tc.name for tc in self.spec.test_cases)

    def abstract_params(self) -> AbstractParams:
        """The study's abstract-model parameters (Table 5.1 defaults with ``[vehicle]`` overrides)."""
        return AbstractParams().with_overrides(source=self.source, **self.spec.vehicle)

    @property
    def outline(self) -> BodyOutline:
        """The body outline the PBS low-speed metrics trace (:class:`BodyOutline` defaults with the
        ``[outline]`` overrides)."""
        return BodyOutline().with_overrides(source=self.source, **self.spec.outline)

    def test_case_params(self) -> dict[str, AbstractParams]:
        """Abstract-model parameters of every test case, by name: ``[vehicle]`` with the test case's
        ``overrides`` (absolute values) and ``factors`` (multiples of the ``[vehicle]`` value)."""
        base = self.abstract_params()
        return {
            tc.name: _scaled(base, tc.factors, self.source).with_overrides(source=self.source, **tc.overrides)
            for tc in self.spec.test_cases
        }

    @cached_property
    def manoeuvre(self) -> Manoeuvre:
        """The study's manoeuvre (the first of ``[[manoeuvres]]`` in a multi-manoeuvre study)."""
        if self.spec.manoeuvres:
            return self.manoeuvre_runs[0][1]
        fields = dict(self.spec.manoeuvre)
        name = fields.pop("name", "ninety-degree-turn")
        return self._build_manoeuvre(("manoeuvre",), str(name), fields, "name")

    @cached_property
    def manoeuvre_runs(self) -> tuple[tuple[str, Manoeuvre, tuple[str, ...]], ...]:
        """(metric-key prefix, manoeuvre, its metric keys) per manoeuvre the campaign runs: one with
        prefix ``""`` for ``[manoeuvre]``, else ``"<label>/"`` for each of ``[[manoeuvres]]``."""
        if not self.spec.manoeuvres:
            return (("", self.manoeuvre, tuple(self.spec.metrics)),)
        return tuple((f"{m.key}/", self._build_manoeuvre(("manoeuvres", i, "parameters"), m.name,
                                                         dict(m.parameters), ("manoeuvres", i, "name")),
                      tuple(m.metrics)) for i, m in enumerate(self.spec.manoeuvres))

    def _build_manoeuvre(self, path: tuple, name: str, fields: dict, name_key) -> Manoeuvre:
        name_path = name_key if isinstance(name_key, tuple) else (*path, name_key)
        try:
            man = make_manoeuvre(str(name), **fields)
        except ParameterError as exc:
            where = name_path if exc.field == "manoeuvre" else (*path, exc.field)
            raise self.error(where, exc.value, exc.reason) from None
        except TypeError as exc:  # an unknown field of the manoeuvre dataclass
            bad = next((k for k in fields if f"'{k}'" in str(exc)), "?")
            raise self.error((*path, bad), fields.get(bad), f"unknown field of manoeuvre {name!r}") from None
        try:
            man.time_grid(self.spec.dt)
        except ParameterError as exc:
            raise self.error(("dt",), self.spec.dt, exc.reason) from None
        return man

    def nominal_values(self) -> dict[str, float]:
        """The deterministic nominal run's parameter values (``[timeseries] nominal``, else medians)."""
        out = {}
        for name, dist in self.spec.uncertain.items():
            out[name] = float(self.spec.timeseries.nominal.get(name, dist.frozen().median()))
        return out

    def with_samples(self, n: int | None) -> Study:
        """A copy with another sample count (the ``--samples`` option); ``None`` keeps it."""
        if n is None or n == self.spec.samples:
            return self
        if not isinstance(n, int | np.integer) or isinstance(n, bool) or not 0 < n <= MAX_SAMPLES:
            raise ParameterError("samples", n, f"must be a positive integer <= {MAX_SAMPLES:,}", "--samples")
        index = getattr(self, "recorded_index", None)
        if index is not None and n > index.n_runs:
            raise ParameterError("samples", n, f"the index {index.path.name} lists {index.n_runs} "
                                 f"recorded runs; the samples are its rows: ask for at most {index.n_runs}",
                                 "--samples")
        spec = self.spec.model_copy(update={"samples": int(n)})
        return Study(spec, self.source, self.base_dir, self._lines)

    def fingerprint(self) -> str:
        """SHA-256 of everything that determines the numbers: the study (all but ``samples``,
        ``chunk_size``, ``[calibration]`` and the statistics of ``[analysis]``) and the source code of
        the models, metrics and campaign (so ``--resume`` never mixes chunks computed by another version
        of the physics)."""
        skip = {"samples": True, "chunk_size": True, "description": True, "analysis": True,
                "calibration": True,
                "metrics": {"__all__": {"functional"}}}
        payload = self.spec.model_dump_json(exclude=skip)
        if self.spec.reference.model == FMU_REFERENCE:   # another FMU at the same path: other numbers
            from bayesval.campaign.fmu import fmu_digest

            payload += fmu_digest(self)
        if self.spec.abstract.model == FMU_ABSTRACT:
            from bayesval.campaign.fmu import ABSTRACT, fmu_digest

            payload += fmu_digest(self, ABSTRACT)
        index = getattr(self, "recorded_index", None)
        if index is not None:  # the recorded runs are data the numbers come from
            payload += index.digest()
        payload += self._user_code_digest()
        return hashlib.sha256((payload + code_fingerprint()).encode()).hexdigest()

    def _user_code_digest(self) -> str:
        """SHA-256 of the source files of the study's user classes (reference, abstract model): an
        edited class computes other numbers."""
        from bayesval.campaign.plugins import class_digest, load_reference_class

        out = ""
        for field, spec in (("reference.model", self.spec.reference.model),
                            ("abstract.model", self.spec.abstract.model)):
            if ":" in spec:
                out += class_digest(load_reference_class(spec, self.base_dir, self.source, field=field))
        return out

    def test_case_changes(self) -> dict[str, dict[str, float]]:
        """What each test case sets, by name: its ``factors`` as the values they give, and its
        ``overrides`` (for a user abstract model, of its keyword arguments)."""
        if self.spec.abstract.model == FMU_ABSTRACT:
            from bayesval.campaign.fmu import test_case_starts

            starts = test_case_starts(self)
            return {tc.name: {k: starts[tc.name][k] for k in (*tc.factors, *tc.overrides)}
                    for tc in self.spec.test_cases}
        if self.spec.abstract.model != BUILTIN_ABSTRACT:
            from bayesval.campaign.abstract import test_case_arguments

            args = test_case_arguments(self)
            return {tc.name: {k: args[tc.name][k] for k in (*tc.factors, *tc.overrides)}
                    for tc in self.spec.test_cases}
        params = self.abstract_params().as_dict()
        return {tc.name: {**{k: params[k] * f for k, f in tc.factors.items()}, **tc.overrides}
                for tc in self.spec.test_cases}

    def __repr__(self) -> str:
        return f"Study({self.name!r}, samples={self.n_samples}, test_cases={list(self.test_case_names)})"


#: packages and modules whose source determines a campaign's numbers
_NUMBER_SOURCES = ("vehicles", "manoeuvres.py", "metrics.py", "campaign/runner.py", "campaign/sampling.py",
                   "campaign/recorded.py", "campaign/differences.py", "campaign/fmu.py")


@functools.cache
def code_fingerprint() -> str:
    """SHA-256 of the source files of :data:`_NUMBER_SOURCES` (vehicle models, manoeuvres, metrics and
    the parts of the campaign that compute numbers), in a fixed order."""
    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for name in _NUMBER_SOURCES:
        path = root / name
        for f in sorted(path.rglob("*.py")) if path.is_dir() else [path]:
            digest.update(f.relative_to(root).as_posix().encode())
            digest.update(f.read_bytes())
    return digest.hexdigest()


# ------------------------------------------------------------------------------------------ loading
def load_study(path: str | Path | None = None) -> Study:
    """Load and validate a study TOML file; ``None`` loads the packaged thesis study (§5.2)."""
    if path is None:
        return packaged_study(DEFAULT_STUDY)
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParameterError(
            "study", str(path), f"cannot read study file: {exc.strerror}", str(path)
        ) from None
    return loads_study(text, source=str(path), base_dir=p.resolve().parent)


def packaged_study(filename: str) -> Study:
    """A study shipped in ``bayesval/studies`` (:data:`DEFAULT_STUDY`, :data:`CALIBRATED_STUDY`)."""
    res = importlib.resources.files("bayesval").joinpath("studies", filename)
    return loads_study(res.read_text(encoding="utf-8"), source=f"bayesval/studies/{filename}")


def loads_study(text: str, source: str = "<study>", base_dir: Path | None = None) -> Study:
    """Parse and validate study TOML ``text``; ``source`` names it in error messages."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+)", str(exc))
        raise StudyConfigError(
            "<toml>", None, f"not valid TOML: {exc}", source, int(m.group(1)) if m else None
        ) from None
    lines = key_lines(text)
    try:
        spec = StudySpec.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = tuple(err["loc"])
        more = len(exc.errors()) - 1
        reason = _reason(err) + (f" (and {more} more error{'s' * (more > 1)})" if more else "")
        value = err.get("input") if err["type"] != "missing" else None
        raise StudyConfigError(_dotted(loc), value, reason, source, _line_of(lines, loc)) from None
    return Study(spec, source=source, base_dir=base_dir, lines=lines)


def _reason(err: dict) -> str:
    kind = err["type"]
    if kind == "extra_forbidden":
        return "unknown key"
    if kind == "missing":
        return "required key is missing"
    msg = err["msg"]
    return msg.removeprefix("Value error, ")


def _dotted(path: tuple) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


# ----------------------------------------------------------------------------- key → line scanning
_BARE = r"[A-Za-z0-9_\-]+|\"[^\"]*\"|'[^']*'"
_KEY = rf"(?:{_BARE})(?:\s*\.\s*(?:{_BARE}))*"
_ASSIGN = re.compile(rf"^\s*({_KEY})\s*=")
_INLINE_KEY = re.compile(rf"[{{,]\s*({_KEY})\s*=")


def _split_key(key: str) -> tuple[str, ...]:
    return tuple(m.group(0).strip("\"'") for m in re.finditer(_BARE, key))


def key_lines(text: str) -> dict[tuple, int]:
    """Map every key path of a TOML document to its 1-based line, e.g. ``("test_cases", 1, "name")``.

    A scanner, not a parser (``tomllib`` parses): it follows ``[table]`` and ``[[array]]`` headers
    (numbering array elements), ``key = value`` lines and the keys of one-line inline tables.
    """
    lines: dict[tuple, int] = {}
    table: tuple = ()
    arrays: dict[tuple, int] = {}

    def with_indices(path: tuple) -> tuple:
        out: tuple = ()
        for part in path:
            out += (part,)
            if out in arrays and out != path:
                out += (arrays[out],)
        return out

    for lineno, raw in enumerate(text.splitlines(), 1):
        s = raw.strip()
        if not s or s.startswith("#"):
            continue
        if s.startswith("[["):
            path = with_indices(_split_key(s[2 : s.find("]]")]))
            arrays[path] = arrays.get(path, -1) + 1
            lines.setdefault(path, lineno)
            table = path + (arrays[path],)
            lines[table] = lineno
        elif s.startswith("["):
            table = with_indices(_split_key(s[1 : s.find("]")]))
            lines.setdefault(table, lineno)
        else:
            m = _ASSIGN.match(s)
            if not m:
                continue
            key = table + _split_key(m.group(1))
            for k in range(len(table) + 1, len(key) + 1):
                lines.setdefault(key[:k], lineno)
            rest = s[m.end() :]
            if rest.lstrip().startswith("{"):
                for im in _INLINE_KEY.finditer(rest):
                    lines.setdefault(key + _split_key(im.group(1)), lineno)
    return lines


def _line_of(lines: dict[tuple, int], path: tuple) -> int | None:
    """Line of ``path`` or of its nearest enclosing key that the scanner found."""
    path = tuple(path)
    while path:
        if path in lines:
            return lines[path]
        path = path[:-1]
    return None
