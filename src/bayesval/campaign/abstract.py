"""The abstract model of a study, one instance per test case (thesis §4.2: the model under validation,
driven by its reference run); the campaign talks only to :class:`bayesval.vehicles.protocol.AbstractModel`.

``[abstract] model`` is

- ``"builtin"`` (default): the single-track model (:func:`bayesval.vehicles.single_track.simulate_abstract`)
  with the ``[vehicle]`` parameters and each test case's ``overrides`` and ``factors``
  (:meth:`bayesval.campaign.config.Study.test_case_params`);
- ``"fmu"``: a Functional Mock-up Unit (:func:`bayesval.campaign.fmu.make_fmu_abstract_models`) driven
  by the reference run's inputs, the test cases' ``overrides`` and ``factors`` as FMU start values;
- ``"package.module:Class"`` or ``"path/to/file.py:Class"`` (relative to the study file): a user class,
  loaded as a user reference is (:func:`~bayesval.campaign.plugins.load_reference_class`) and built
  once per test case as ``Class(**arguments)``: the keyword arguments of ``[abstract.params]``, with the
  test case's ``overrides`` (absolute values) and ``factors`` (multiples of the value in
  ``[abstract.params]``, else of the keyword's default in the class's signature) in their place.
"""

from __future__ import annotations

import inspect
import numbers
from dataclasses import fields

import numpy as np
import xarray as xr

from bayesval.campaign.config import BUILTIN_ABSTRACT, FMU_ABSTRACT, Study
from bayesval.campaign.plugins import load_reference_class
from bayesval.errors import ParameterError, SimulationError
from bayesval.manoeuvres import Manoeuvre
from bayesval.vehicles.inputs import DriveInputs
from bayesval.vehicles.params import AbstractParams
from bayesval.vehicles.protocol import AbstractModel


class SingleTrack:
    """The built-in abstract model as an :class:`AbstractModel`: the single-track model with fixed
    parameters; every :class:`AbstractParams` field may vary per sample."""

    uncertain = frozenset(f.name for f in fields(AbstractParams))

    def __init__(self, params: AbstractParams) -> None:
        self.params = params

    def simulate(self, samples: dict[str, np.ndarray], manoeuvre: Manoeuvre, dt: float,
                 inputs: DriveInputs) -> xr.Dataset:
        from bayesval.vehicles.single_track import simulate_abstract

        return simulate_abstract(self.params, manoeuvre, dt=dt, inputs=inputs, per_sample=samples or None)


def is_builtin(study: Study) -> bool:
    return study.spec.abstract.model == BUILTIN_ABSTRACT


def abstract_class(study: Study) -> type:
    """The user class of ``[abstract] model``; a name that does not load is an error at that key."""
    spec = study.spec.abstract.model
    try:
        cls = load_reference_class(spec, study.base_dir, study.source, field="abstract.model")
    except ParameterError as exc:
        raise study.error(("abstract", "model"), spec, exc.reason) from None
    if not callable(getattr(cls, "simulate", None)):
        raise study.error(("abstract", "model"), spec, _NOT_PROTOCOL)
    return cls


_NOT_PROTOCOL = ("does not satisfy the AbstractModel protocol (needs `uncertain` and "
                 "`simulate(samples, manoeuvre, dt, inputs)`)")


def _keywords(cls: type) -> tuple[dict[str, inspect.Parameter], bool]:
    """The keyword parameters of ``cls(...)`` and whether it takes any keyword (``**kwargs``)."""
    try:
        params = inspect.signature(cls).parameters
    except (TypeError, ValueError):  # no signature to read: the class itself decides
        return {}, True
    named = {k: p for k, p in params.items()
             if p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)}
    return named, any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())


def _is_number(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def test_case_arguments(study: Study) -> dict[str, dict[str, object]]:
    """The keyword arguments of the user class per test case: ``[abstract.params]``, then the test
    case's ``factors`` (× the ``[abstract.params]`` value, else × the signature's default) and
    ``overrides``; a keyword the class does not take is an error at its key."""
    cls = abstract_class(study)
    spec = study.spec.abstract
    named, any_keyword = _keywords(cls)
    name = spec.model.rpartition(":")[2]

    def accepted(path: tuple, key: str, value: object) -> None:
        if not any_keyword and key not in named:
            raise study.error(path, value, f"not a keyword argument of {name}; it takes {sorted(named)}")

    for key, value in spec.params.items():
        accepted(("abstract", "params", key), key, value)
    out = {}
    for i, tc in enumerate(study.spec.test_cases):
        args: dict[str, object] = dict(spec.params)
        for key, factor in tc.factors.items():
            accepted(("test_cases", i, "factors", key), key, factor)
            default = named[key].default if key in named else inspect.Parameter.empty
            base = spec.params.get(key, default)
            if not _is_number(base):
                raise study.error(("test_cases", i, "factors", key), factor,
                                  f"a factor multiplies the value in [abstract.params], else the default of "
                                  f"{name}'s keyword {key}, and there is no number to multiply: give {key} "
                                  "in [abstract.params] or use overrides")
            args[key] = float(base) * factor
        for key, value in tc.overrides.items():
            accepted(("test_cases", i, "overrides", key), key, value)
            args[key] = value
        out[tc.name] = args
    return out


def make_abstract_models(study: Study) -> dict[str, AbstractModel]:
    """The abstract model of every test case, by name, checked against :class:`AbstractModel`."""
    if is_builtin(study):
        return {name: SingleTrack(params) for name, params in study.test_case_params().items()}
    if study.spec.abstract.model == FMU_ABSTRACT:
        from bayesval.campaign.fmu import make_fmu_abstract_models

        return make_fmu_abstract_models(study)
    cls = abstract_class(study)
    spec = study.spec.abstract.model
    models = {}
    for i, (tc, (name, args)) in enumerate(zip(study.spec.test_cases, test_case_arguments(study).items(),
                                                strict=True)):
        try:
            model = cls(**args)
        except ParameterError as exc:  # the class refuses a value: at the key that gave it
            key = str(exc.field)
            where = (("test_cases", i, "overrides", key) if key in tc.overrides else
                     ("test_cases", i, "factors", key) if key in tc.factors else
                     ("abstract", "params", key) if key in study.spec.abstract.params else ("test_cases", i))
            raise study.error(where, exc.value, f"{spec} refuses it: {exc.reason}") from None
        except Exception as exc:  # a user class's own error: a study error, not a bug of ours
            raise study.error(("test_cases", i), args, f"{spec} does not accept the arguments of test "
                              f"case {name}: {type(exc).__name__}: {exc}") from None
        if not isinstance(model, AbstractModel):
            raise study.error(("abstract", "model"), spec, _NOT_PROTOCOL)
        try:
            inspect.signature(model.simulate).bind({}, None, 0.01, None)
        except TypeError:
            raise study.error(("abstract", "model"), spec, "its simulate must take (samples, manoeuvre, dt, "
                              "inputs): the reference's drive inputs come last") from None
        except ValueError:  # no signature to read
            pass
        models[name] = model
    return models


def abstract_uncertain(study: Study) -> frozenset[str]:
    """The per-sample parameters the study's abstract model takes (any test case's)."""
    if is_builtin(study):
        return SingleTrack.uncertain
    return frozenset().union(*(frozenset(m.uncertain) for m in abstract_models_for(study).values()))


def checked_run(run: object, n: int, study: Study, test_case: str) -> xr.Dataset:
    """A user model's run, checked for what the campaign reads of it: a Dataset of ``n`` samples
    with the ``failed`` and ``failure_reason`` flags."""
    spec = study.spec.abstract.model
    if not isinstance(run, xr.Dataset):
        raise SimulationError(f"abstract model {spec} ({test_case}) returned {type(run).__name__}, not an "
                              "xarray Dataset")
    if run.sizes.get("sample") != n:
        raise SimulationError(f"abstract model {spec} ({test_case}) returned {run.sizes.get('sample')} "
                              f"samples for {n}")
    missing = [k for k in ("failed", "failure_reason") if k not in run]
    if missing:
        raise SimulationError(f"abstract model {spec} ({test_case}) returned no {' or '.join(missing)} "
                              "(per-sample flags: False and '' for a run that completed)")
    return run


_MODELS: dict[str, dict[str, AbstractModel]] = {}


def abstract_models_for(study: Study) -> dict[str, AbstractModel]:
    """The study's abstract models, built once per process (as :func:`~.plugins.reference_for`)."""
    key = study.fingerprint() + repr(study.base_dir)
    if key not in _MODELS:
        if len(_MODELS) > 8:
            _MODELS.clear()
        _MODELS[key] = make_abstract_models(study)
    return _MODELS[key]
