"""A reference model given as a Functional Mock-up Unit (``[reference] model = "fmu"``), simulated with
FMPy as FMI 2.0 co-simulation (thesis §4.1: the implementation model may come from any tool).

:func:`fmu_setup` reads the FMU's model description (validated by FMPy) and resolves the study's maps,
each defaulting to identical names in SI units:

- ``[reference.parameters]``: uncertain parameter → FMU parameter start value ``scale · x + offset``;
- ``[reference] params``: fixed start values of FMU parameters, by FMU name;
- ``[reference.inputs]``: ``steer`` [rad] and, if the FMU has it, ``vx_target`` [m/s] → FMU inputs,
  fed at every communication point from the manoeuvre;
- ``[reference.outputs]``: every variable of :data:`~bayesval.vehicles.outputs.VARIABLES` (but
  ``steer``, which is the input fed), ``m_add1`` and ``m_add2`` [kg] (read after initialization),
  and those of :data:`~bayesval.vehicles.outputs.OPTIONAL_VARIABLES` the FMU has → FMU outputs.

Units convert with pint (the study's ``unit``, else the FMU's declared unit, else bayesval's). A name
the FMU lacks, a variable of the wrong causality or a unit that cannot convert is a
:class:`~bayesval.campaign.config.StudyConfigError` at the study key, naming the FMU variable and what
the FMU has instead. :class:`FmuReference` runs one FMU instance per process, reset between samples;
a sample whose run fails (an FMI error status, a NaN output) is flagged with the FMU's log message and
the other samples complete.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import re
import shutil
import tempfile
import weakref
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from bayesval.campaign.config import Study
from bayesval.errors import ParameterError
from bayesval.manoeuvres import Manoeuvre
from bayesval.vehicles.outputs import OPTIONAL_VARIABLES, VARIABLES, make_dataset

#: per-sample outputs of a reference run [kg] (§4.2), read once after initialization
PER_SAMPLE = {"m_add1": "kg", "m_add2": "kg"}
#: bayesval's drive inputs of an FMU reference and their SI units
INPUTS = {"steer": "rad", "vx_target": "m/s"}


@functools.cache
def _units():
    import pint

    return pint.UnitRegistry()


def _pint_name(unit: str) -> str:
    """An FMI unit name as pint reads it: ``m/s2`` → ``m/s^2``, ``1`` and ``""`` → dimensionless."""
    unit = unit.strip()
    return "dimensionless" if unit in ("", "1", "-") else re.sub(r"([A-Za-z])(\d+)", r"\1^\2", unit)


def conversion(unit_from: str, unit_to: str) -> tuple[float, float]:
    """(factor, offset) with ``value_to = factor · value_from + offset``; ValueError if they do not
    convert (pint)."""
    ureg = _units()
    try:
        a, b = ureg.Quantity(0.0, _pint_name(unit_from)), ureg.Quantity(1.0, _pint_name(unit_from))
        offset = float(a.to(_pint_name(unit_to)).magnitude)
        return float(b.to(_pint_name(unit_to)).magnitude) - offset, offset
    except Exception as exc:  # pint's UndefinedUnitError, DimensionalityError, parser errors
        raise ValueError(f"unit {unit_from!r} cannot convert to {unit_to!r} ({type(exc).__name__}: {exc})"
                         ) from None


@dataclass(frozen=True)
class Mapped:
    """One mapped FMU variable: value reference, type, and the affine map bayesval ↔ FMU."""

    name: str
    vr: int
    type: str
    factor: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class FmuSetup:
    """The resolved maps of an FMU reference (picklable; the FMU itself is opened per process)."""

    path: Path
    guid: str
    model_identifier: str
    parameters: dict[str, Mapped]          # uncertain name -> FMU start value (factor = scale)
    fixed: dict[str, tuple[Mapped, object]]  # FMU name -> (variable, start value)
    inputs: dict[str, Mapped]              # bayesval input -> FMU input (bayesval → FMU units)
    outputs: dict[str, Mapped]             # bayesval variable -> FMU output (FMU → bayesval units)
    step: float | None


def _fmu_path(study: Study) -> Path:
    spec = study.spec.reference
    if not spec.path:
        raise study.error(("reference", "path"), None, 'model = "fmu" needs path = "file.fmu"')
    path = Path(spec.path)
    if not path.is_absolute() and study.base_dir is not None:
        path = study.base_dir / path
    if not path.is_file():
        raise study.error(("reference", "path"), spec.path, f"FMU file {path} does not exist")
    return path


def fmu_digest(study: Study) -> str:
    """SHA-256 of the study's FMU file (part of the study's fingerprint)."""
    return hashlib.sha256(_fmu_path(study).read_bytes()).hexdigest()


def _choices(variables: dict, causality: str) -> str:
    names = sorted(n for n, v in variables.items() if v.causality == causality)
    shown = ", ".join(names[:40]) + (f", … ({len(names)} in all)" if len(names) > 40 else "")
    return f"its {causality}s: {shown or 'none'}"


def fmu_setup(study: Study) -> FmuSetup:
    """Read and validate the study's FMU and resolve its maps (errors at the study keys)."""
    from fmpy import read_model_description

    spec = study.spec.reference
    path = _fmu_path(study)
    try:
        md = read_model_description(str(path), validate=True)
    except Exception as exc:  # FMPy raises plain exceptions listing the problems of the description
        raise study.error(("reference", "path"), spec.path, f"not a valid FMU: {exc}") from None
    if md.fmiVersion != "2.0" or md.coSimulation is None:
        raise study.error(("reference", "path"), spec.path,
                          f"need an FMI 2.0 co-simulation FMU; this is FMI {md.fmiVersion}"
                          f"{'' if md.coSimulation else ' without co-simulation'}")
    variables = {v.name: v for v in md.modelVariables}

    def lookup(key: tuple, name: str, causalities: tuple[str, ...]):
        var = variables.get(name)
        if var is None:
            raise study.error(key, name, f"the FMU has no variable {name!r}; "
                                         f"{_choices(variables, causalities[0])}")
        if var.causality not in causalities:
            raise study.error(key, name, f"FMU variable {name!r} has causality {var.causality!r}, "
                                         f"needs {' or '.join(map(repr, causalities))}; "
                                         f"{_choices(variables, causalities[0])}")
        return var

    def converted(key: tuple, var, unit: str | None, si: str, to_fmu: bool) -> Mapped:
        given = unit if unit is not None else (var.unit or var.declaredType and var.declaredType.unit or si)
        try:
            factor, offset = conversion(si, given) if to_fmu else conversion(given, si)
        except ValueError as exc:
            raise study.error(key, given, f"FMU variable {var.name!r}: {exc}") from None
        return Mapped(var.name, var.valueReference, var.type, factor, offset)

    parameters = {}
    for name in study.spec.uncertain:
        entry = spec.parameters.get(name)
        target = (entry.name if entry and entry.name else name)
        if entry is None and (target not in variables or variables[target].causality != "parameter"):
            continue   # not for the FMU (the abstract model's, or an error of the campaign's split)
        var = lookup(("reference", "parameters", name, "name"), target, ("parameter",))
        parameters[name] = Mapped(var.name, var.valueReference, var.type,
                                  entry.scale if entry else 1.0, entry.offset if entry else 0.0)
    for name in spec.parameters:
        if name not in study.spec.uncertain:
            raise study.error(("reference", "parameters", name), name,
                              f"not an uncertain parameter; uncertain: {sorted(study.spec.uncertain)}")
    fixed = {}
    for name, value in spec.params.items():
        var = lookup(("reference", "params", name), name, ("parameter",))
        fixed[name] = (Mapped(var.name, var.valueReference, var.type), value)
    inputs = {}
    for name, si in INPUTS.items():
        entry = spec.inputs.get(name)
        target = entry.name if entry and entry.name else name
        if name == "vx_target" and entry is None and target not in variables:
            continue   # the FMU runs at its own speed
        var = lookup(("reference", "inputs", name), target, ("input",))
        inputs[name] = converted(("reference", "inputs", name, "unit"), var, entry.unit if entry else None,
                                 si, to_fmu=True)
    known = {**{k: u for k, (u, _) in VARIABLES.items()}, **PER_SAMPLE,
             **{k: u for k, (u, _) in OPTIONAL_VARIABLES.items()}}
    for name in spec.outputs:
        if name not in known:
            raise study.error(("reference", "outputs", name), name,
                              f"not a bayesval variable; known: {sorted(known)}")
    outputs = {}
    for name, si in known.items():
        entry = spec.outputs.get(name)
        target = entry.name if entry and entry.name else name
        required = name in VARIABLES or name in PER_SAMPLE
        if entry is None and (name == "steer" or (not required and target not in variables)):
            continue
        var = lookup(("reference", "outputs", name), target, ("output",) if name != "steer" else
                     ("output", "input"))
        outputs[name] = converted(("reference", "outputs", name, "unit"), var,
                                  entry.unit if entry else None, si, to_fmu=False)
    step = spec.step
    if step is not None:
        ratio = study.spec.dt / step
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise study.error(("reference", "step"), step,
                              f"the study's dt = {study.spec.dt:g} s must be a whole multiple of it")
    return FmuSetup(path, md.guid, md.coSimulation.modelIdentifier, parameters, fixed, inputs, outputs, step)


class _Instance:
    """One instantiated FMU (FMPy ``FMU2Slave``) with a logger that keeps its messages."""

    def __init__(self, setup: FmuSetup) -> None:
        from fmpy import extract
        from fmpy.fmi2 import (
            FMU2Slave,
            calloc,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
            free,
        )

        self.folder = tempfile.mkdtemp(prefix="bayesval_fmu_")
        weakref.finalize(self, shutil.rmtree, self.folder, True)
        extract(str(setup.path), self.folder)
        self.messages: list[str] = []

        def logger(env, instance, status, category, message):
            self.messages.append((message or b"").decode("utf-8", "replace"))

        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.fmu = FMU2Slave(guid=setup.guid, unzipDirectory=self.folder,
                             modelIdentifier=setup.model_identifier, instanceName="bayesval")
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        self.used = False

    def set(self, mapped: list[Mapped], values: list) -> None:
        for m, v in zip(mapped, values, strict=True):
            if m.type == "Real":
                self.fmu.setReal([m.vr], [float(v)])
            elif m.type == "Boolean":
                self.fmu.setBoolean([m.vr], [bool(v)])
            elif m.type in ("Integer", "Enumeration"):
                self.fmu.setInteger([m.vr], [int(v)])
            else:
                self.fmu.setString([m.vr], [str(v)])


class FmuReference:
    """A study's FMU as a :class:`~bayesval.vehicles.protocol.ReferenceModel` (picklable; the FMU is
    opened once per process, on the first :meth:`simulate`)."""

    def __init__(self, study: Study) -> None:
        self.setup = fmu_setup(study)
        self.uncertain = frozenset(self.setup.parameters)
        self._instance: _Instance | None = None

    def __getstate__(self):
        return {**self.__dict__, "_instance": None}

    def simulate(self, samples: dict[str, np.ndarray], manoeuvre: Manoeuvre, dt: float) -> xr.Dataset:
        """Every sample through ``manoeuvre``, recorded on the grid of ``dt`` [s]."""
        s = self.setup
        t = manoeuvre.time_grid(dt)
        sub = 1 if s.step is None else round(dt / s.step)
        h = dt / sub
        tc = np.linspace(0.0, t[-1], sub * (t.size - 1) + 1)   # communication points
        if manoeuvre.closed_loop:
            # the FMU is steered from outside, step by step from a table: no driver closes its loop
            raise ParameterError("manoeuvre", manoeuvre.name,
                                 "is closed-loop (a driver steers the reference along a path) and an FMU "
                                 "reference takes its steer as an input: run it with the built-in "
                                 "reference, or give the FMU's own closed-loop runs as a recorded "
                                 "reference with a steer channel", str(s.path))
        feed = {"steer": np.asarray(manoeuvre.steer(tc), float),
                "vx_target": np.full(tc.size, float(manoeuvre.speed))}
        inputs = [s.inputs[k] for k in s.inputs]
        u = np.stack([m.factor * feed[k] + m.offset for k, m in s.inputs.items()], axis=1)
        n = len(next(iter(samples.values()))) if samples else 1
        series = {k: m for k, m in s.outputs.items() if k not in PER_SAMPLE}
        out = np.full((len(series), n, t.size), np.nan)
        per = np.full((len(PER_SAMPLE), n), np.nan)
        failed = np.zeros(n, bool)
        reasons = [""] * n
        for i in range(n):
            values = {k: float(np.asarray(samples[k])[i]) for k in s.parameters}
            reason = self._run(values, tc, h, sub, u, inputs, series, out[:, i], per[:, i])
            if reason:
                failed[i] = True
                reasons[i] = reason
        data = {k: out[j] for j, k in enumerate(series)}
        if "steer" not in data:   # the angle fed to the FMU
            data["steer"] = np.broadcast_to(feed["steer"][::sub], (n, t.size)).copy()
        ds = make_dataset(t, data, model="fmu", failed=failed, failure_reason=reasons,
                          attrs={"manoeuvre": manoeuvre.name, "dt": float(dt), "fmu": s.path.name})
        ds.update({k: ("sample", per[j], {"units": "kg"}) for j, k in enumerate(PER_SAMPLE)})
        ds.update({k: ("sample", np.asarray(v, float)) for k, v in samples.items()})
        return ds

    def _open(self) -> _Instance:
        inst = self._instance
        if inst is None:
            inst = self._instance = _Instance(self.setup)
        elif inst.used:
            try:
                inst.fmu.reset()
            except Exception:   # an FMU that cannot reset after an error: a new instance
                inst = self._instance = _Instance(self.setup)
        inst.used = True
        inst.messages.clear()
        return inst

    def _run(self, values, tc, h, sub, u, inputs, series, out, per) -> str:
        """One sample; fills ``out`` (variable, time) and ``per``; returns "" or the failure reason."""
        s = self.setup
        inst = self._open()
        fmu = inst.fmu
        vr_out = (ctypes.c_uint * len(series))(*[m.vr for m in series.values()])
        buf = (ctypes.c_double * len(series))()
        vr_in = (ctypes.c_uint * len(inputs))(*[m.vr for m in inputs])
        ubuf = (ctypes.c_double * len(inputs))()
        factor = np.array([m.factor for m in series.values()])
        offset = np.array([m.offset for m in series.values()])
        names = list(series)
        k = 0
        try:
            fmu.setupExperiment(startTime=0.0, stopTime=float(tc[-1]))
            inst.set([m for m, _ in s.fixed.values()], [v for _, v in s.fixed.values()])
            inst.set([s.parameters[k] for k in values],
                     [s.parameters[k].factor * v + s.parameters[k].offset for k, v in values.items()])
            fmu.enterInitializationMode()
            ubuf[:] = u[0].tolist()
            fmu.fmi2SetReal(fmu.component, vr_in, len(inputs), ubuf)
            fmu.exitInitializationMode()
            pvr = [s.outputs[k] for k in PER_SAMPLE]
            raw = fmu.getReal([m.vr for m in pvr])
            per[:] = [m.factor * v + m.offset for m, v in zip(pvr, raw, strict=True)]
            for k in range(tc.size):
                if k:
                    fmu.fmi2DoStep(fmu.component, float(tc[k - 1]), h, 1)
                    ubuf[:] = u[k].tolist()
                    fmu.fmi2SetReal(fmu.component, vr_in, len(inputs), ubuf)
                if k % sub == 0:
                    fmu.fmi2GetReal(fmu.component, vr_out, len(series), buf)
                    row = factor * np.frombuffer(buf, float) + offset
                    if not np.isfinite(row).all():
                        bad = names[int(np.flatnonzero(~np.isfinite(row))[0])]
                        out[:, k // sub:] = np.nan
                        value = row[names.index(bad)]
                        return f"FMU output {series[bad].name} is {value} at t = {tc[k]:.2f} s"
                    out[:, k // sub] = row
        except Exception as exc:
            out[:, -(-k // sub):] = np.nan
            log = "; ".join(m for m in inst.messages if m) or str(exc)
            return f"FMU failed at t = {tc[k]:.2f} s: {log}"
        return ""
