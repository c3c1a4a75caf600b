"""Loading the reference model of a study: the built-in open model or a user class ``module:Class``.

The campaign talks only to :class:`bayesval.vehicles.protocol.ReferenceModel` (thesis §4.1: the
implementation model may be a high-order model, or driving data). ``[reference] model`` is

- ``"builtin"``: ``bayesval.vehicles.reference.ReferenceModel(ReferenceParams().with_overrides(**params))``;
- ``"package.module:Class"``: imported with :mod:`importlib`, built as ``Class(**params)``;
- ``"path/to/file.py:Class"``: the file is loaded by path (relative paths from the study file's folder);
- ``"fmu"``: a Functional Mock-up Unit simulated with FMPy (:class:`bayesval.campaign.fmu.FmuReference`).
- ``"recorded"``: recorded runs (:mod:`bayesval.campaign.recorded`), an index of run files and a channel map.
- ``"measured"``: measured metric values (:mod:`bayesval.campaign.measured`); the campaign's runs are
  those of the built-in model, which drives the abstract model at the sampled conditions.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import sys
from pathlib import Path

from bayesval.campaign.config import (
    BUILTIN_REFERENCE,
    FMU_REFERENCE,
    MEASURED_REFERENCE,
    RECORDED_REFERENCE,
    Study,
)
from bayesval.errors import ParameterError
from bayesval.vehicles.protocol import ReferenceModel


def load_reference_class(spec: str, base_dir: Path | None = None, source: str | None = None,
                         field: str = "reference.model") -> type:
    """The class named by ``"module:Class"`` or ``"file.py:Class"``; errors name ``field`` (the study
    key it came from: ``reference.model`` or ``abstract.model``)."""
    module_name, _, class_name = spec.rpartition(":")
    if not module_name or not class_name:
        raise ParameterError(field, spec, "expected 'module:Class' or 'file.py:Class'", source)
    try:
        if module_name.endswith(".py"):
            path = Path(module_name)
            if not path.is_absolute() and base_dir is not None:
                path = base_dir / path
            if not path.is_file():
                raise ParameterError(field, spec, f"file {path} does not exist", source)
            unique = "bayesval_user_reference_" + hashlib.sha1(str(path.resolve()).encode()).hexdigest()[:12]
            module = sys.modules.get(unique)
            if module is None:
                loader_spec = importlib.util.spec_from_file_location(unique, path)
                module = importlib.util.module_from_spec(loader_spec)
                sys.modules[unique] = module
                loader_spec.loader.exec_module(module)
        else:
            module = importlib.import_module(module_name)
    except ParameterError:
        raise
    except Exception as exc:
        raise ParameterError(
            field, spec, f"cannot import {module_name}: {type(exc).__name__}: {exc}", source
        ) from None
    cls = getattr(module, class_name, None)
    if not isinstance(cls, type):
        raise ParameterError(field, spec, f"{module_name} has no class {class_name}", source)
    return cls


def class_digest(cls: type) -> str:
    """SHA-256 of the source file that defines the user class ``cls`` (part of a study's fingerprint:
    an edited user model computes other numbers); empty for a class without a source file."""
    try:
        path = inspect.getsourcefile(cls)
    except TypeError:  # a built-in or compiled class
        return ""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest() if path else ""


def make_reference(study: Study) -> ReferenceModel:
    """Build the study's reference model and check it satisfies the protocol and the uncertain names."""
    ref_spec = study.spec.reference
    source = study.source
    if ref_spec.model in (BUILTIN_REFERENCE, MEASURED_REFERENCE):  # measured: the built-in model drives
        from bayesval.vehicles.reference import ReferenceModel as Builtin
        from bayesval.vehicles.reference_params import ReferenceParams

        try:
            params = ReferenceParams().with_overrides(source=source, **ref_spec.params)
        except ParameterError as exc:
            raise study.error(("reference", "params", exc.field), exc.value, exc.reason) from None
        except (TypeError, ValueError) as exc:  # e.g. a string where a number is needed
            raise study.error(("reference", "params"), dict(ref_spec.params),
                              f"not parameters of the built-in reference model: {exc}") from None
        model = Builtin(params)
    elif ref_spec.model == FMU_REFERENCE:
        from bayesval.campaign.fmu import FmuReference

        model = FmuReference(study)
    elif ref_spec.model == RECORDED_REFERENCE:
        from bayesval.campaign.recorded import make_recorded

        model = make_recorded(study)
    else:
        cls = load_reference_class(ref_spec.model, study.base_dir, source)
        try:
            model = cls(**ref_spec.params)
        except ParameterError as exc:
            key = ("reference", "params", *((exc.field,) if exc.field in ref_spec.params else ()))
            raise study.error(key, exc.value, exc.reason) from None
        except Exception as exc:  # the user's class refuses its arguments: a study error, not a bug of ours
            raise study.error(
                ("reference", "params"),
                dict(ref_spec.params),
                f"{ref_spec.model} does not accept these arguments: {type(exc).__name__}: {exc}",
            ) from None
    if not isinstance(model, ReferenceModel):
        raise study.error(
            ("reference", "model"),
            ref_spec.model,
            "does not satisfy the ReferenceModel protocol (needs `uncertain` and `simulate`)",
        )
    return model


_MODELS: dict[str, ReferenceModel] = {}


def reference_for(study: Study) -> ReferenceModel:
    """The study's reference model, built once per process (workers reuse it across chunks)."""
    key = study.fingerprint() + repr(study.base_dir)
    if key not in _MODELS:
        if len(_MODELS) > 8:
            _MODELS.clear()
        _MODELS[key] = make_reference(study)
    return _MODELS[key]
