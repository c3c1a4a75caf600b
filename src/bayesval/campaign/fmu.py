"""Functional Mock-up Units in a study, simulated with FMPy as co-simulation (FMI 2.0 or 3.0; thesis
§4.1: either model may come from any tool): the reference (``[reference] model = "fmu"``) and the
abstract model (``[abstract] model = "fmu"``).

:func:`fmu_setup` reads the FMU's model description (validated by FMPy) and resolves the study's maps
for one :class:`Role`, each defaulting to identical names in SI units:

- ``parameters``: uncertain parameter → FMU parameter start value ``scale · x + offset``;
- ``params``: fixed start values of FMU parameters, by FMU name (the abstract model's test cases'
  ``overrides`` and ``factors`` add to them, :func:`test_case_starts`);
- ``inputs``: the role's drive inputs → FMU inputs, fed at every communication point (the reference:
  ``steer`` [rad] and, if the FMU has it, ``vx_target`` [m/s] from the manoeuvre; the abstract model:
  ``steer`` from the manoeuvre, ``vx1`` [m/s] and ``fz_11`` … ``fz_23`` [N] from the reference run),
  and per-sample drive inputs → FMU parameter start values (the abstract model's ``m_add1``,
  ``m_add2`` [kg], :class:`~bayesval.vehicles.inputs.DriveInputs`);
- ``outputs``: the role's variables of :data:`~bayesval.vehicles.outputs.VARIABLES` (but the inputs
  fed), its per-sample outputs read after initialization (the reference's ``m_add1``, ``m_add2``
  [kg]) and those of :data:`~bayesval.vehicles.outputs.OPTIONAL_VARIABLES` the FMU has → FMU outputs.

Units convert with pint (the study's ``unit``, else the FMU's declared unit, else bayesval's). A name
the FMU lacks, a variable of the wrong causality or a unit that cannot convert is a
:class:`~bayesval.campaign.config.StudyConfigError` at the study key, naming the FMU variable and what
the FMU has instead. :class:`FmuRunner` runs one FMU instance per process, reset between samples; a
sample whose run fails (an FMI error status, a NaN output) is flagged with the FMU's log message and
the other samples complete. An FMU without co-simulation (model exchange only) is refused.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import re
import shutil
import tempfile
import weakref
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr

from bayesval.campaign.config import Study
from bayesval.errors import ParameterError
from bayesval.manoeuvres import Manoeuvre
from bayesval.vehicles.inputs import DriveInputs
from bayesval.vehicles.integration import cubic_to_stage_grid, stage_times
from bayesval.vehicles.outputs import AXLES, OPTIONAL_VARIABLES, VARIABLES, make_dataset

#: per-sample outputs of a reference run [kg] (§4.2), read once after initialization
PER_SAMPLE = {"m_add1": "kg", "m_add2": "kg"}
#: bayesval's drive inputs of an FMU reference and their SI units
INPUTS = {"steer": "rad", "vx_target": "m/s"}
#: the abstract model's drive inputs from the reference run (§4.2): time series fed as FMU inputs …
ABSTRACT_INPUTS = {"steer": "rad", "vx1": "m/s", **{f"fz_{a}": "N" for a in AXLES}}
#: … and the added masses [kg], per sample, as FMU parameter start values
ABSTRACT_STARTS = {"m_add1": "kg", "m_add2": "kg"}
#: FMI versions the runner imports (co-simulation)
FMI_VERSIONS = ("2.0", "3.0")


@dataclass(frozen=True)
class Role:
    """What one model of a study exchanges with its FMU: the study section, drive inputs fed as FMU
    inputs (name → SI unit; ``optional`` ones only when mapped or present), drive inputs set as FMU
    parameter start values, the outputs it must have (``required``), the time series fed rather than
    read (``fed``), and per-sample outputs read after initialization."""

    section: str
    inputs: dict[str, str]
    optional: frozenset[str] = frozenset()
    starts: dict[str, str] = field(default_factory=dict)
    required: dict[str, str] = field(default_factory=dict)
    fed: frozenset[str] = frozenset()
    per_sample: dict[str, str] = field(default_factory=dict)


_SERIES = {k: u for k, (u, _) in VARIABLES.items()}
REFERENCE = Role("reference", INPUTS, optional=frozenset({"vx_target"}), required=_SERIES,
                 fed=frozenset({"steer"}), per_sample=PER_SAMPLE)
ABSTRACT = Role("abstract", ABSTRACT_INPUTS, starts=ABSTRACT_STARTS,
                required={k: u for k, u in _SERIES.items() if k not in ABSTRACT_INPUTS},
                fed=frozenset(ABSTRACT_INPUTS))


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
    """The resolved maps of a study's FMU for one :class:`Role` (picklable; the FMU itself is opened
    per process). ``fmi_version`` is ``"2.0"`` or ``"3.0"``; ``tunable`` holds every FMU parameter by
    name with its start value (test-case starts are checked against it)."""

    path: Path
    guid: str
    model_identifier: str
    parameters: dict[str, Mapped]          # uncertain name -> FMU start value (factor = scale)
    fixed: dict[str, tuple[Mapped, object]]  # FMU name -> (variable, start value)
    inputs: dict[str, Mapped]              # bayesval input -> FMU input (bayesval → FMU units)
    outputs: dict[str, Mapped]             # bayesval variable -> FMU output (FMU → bayesval units)
    step: float | None
    fmi_version: str = "2.0"
    starts: dict[str, Mapped] = field(default_factory=dict)   # per-sample drive input -> FMU start
    per_sample: tuple[str, ...] = tuple(PER_SAMPLE)          # outputs read once after initialization
    tunable: dict[str, tuple[Mapped, object]] = field(default_factory=dict)
    interface: str = "co-simulation"   # or "model exchange" (FMI 3.0): bayesval integrates
    n_states: int = 0
    n_events: int = 0


def _spec(study: Study, role: Role):
    return getattr(study.spec, role.section)


def _fmu_path(study: Study, role: Role = REFERENCE) -> Path:
    spec = _spec(study, role)
    if not spec.path:
        raise study.error((role.section, "path"), None, 'model = "fmu" needs path = "file.fmu"')
    path = Path(spec.path)
    if not path.is_absolute() and study.base_dir is not None:
        path = study.base_dir / path
    if not path.is_file():
        raise study.error((role.section, "path"), spec.path, f"FMU file {path} does not exist")
    return path


def fmu_digest(study: Study, role: Role = REFERENCE) -> str:
    """SHA-256 of the study's FMU file of ``role`` (part of the study's fingerprint)."""
    return hashlib.sha256(_fmu_path(study, role).read_bytes()).hexdigest()


def _choices(variables: dict, causality: str) -> str:
    names = sorted(n for n, v in variables.items() if v.causality == causality)
    shown = ", ".join(names[:40]) + (f", … ({len(names)} in all)" if len(names) > 40 else "")
    return f"its {causality}s: {shown or 'none'}"


#: FMI 3.0 type names as FMI 2.0's (the runner sets and gets by these)
_TYPES = {"Float64": "Real", "Float32": "Real", "Int32": "Integer", "Int64": "Integer", "Int16": "Integer",
          "Int8": "Integer", "UInt8": "Integer", "UInt16": "Integer", "UInt32": "Integer",
          "UInt64": "Integer"}


def _start(var) -> object:
    """A variable's start value as Python (None without one)."""
    raw = var.start
    if raw is None:
        return None
    kind = _TYPES.get(var.type, var.type)
    try:
        if kind == "Real":
            return float(raw)
        if kind in ("Integer", "Enumeration"):
            return int(raw)
        if kind == "Boolean":
            return str(raw).strip().lower() in ("true", "1")
    except ValueError:
        return None
    return raw


def fmu_setup(study: Study, role: Role = REFERENCE) -> FmuSetup:
    """Read and validate the study's FMU of ``role`` and resolve its maps (errors at the study keys)."""
    from fmpy import read_model_description

    spec = _spec(study, role)
    sec = role.section
    path = _fmu_path(study, role)
    try:
        md = read_model_description(str(path), validate=True)
    except Exception as exc:  # FMPy raises plain exceptions listing the problems of the description
        raise study.error((sec, "path"), spec.path, f"not a valid FMU: {exc}") from None
    if md.fmiVersion not in FMI_VERSIONS:
        raise study.error((sec, "path"), spec.path,
                          f"need an FMI {' or '.join(FMI_VERSIONS)} FMU; this is FMI {md.fmiVersion}")
    if md.coSimulation is None and (md.modelExchange is None or md.fmiVersion != "3.0"):
        kind = "model exchange" if md.modelExchange else "without an interface"
        raise study.error((sec, "path"), spec.path,
                          "need a co-simulation FMU (FMI 2.0 or 3.0) or an FMI 3.0 model-exchange FMU; "
                          f"this is FMI {md.fmiVersion} {kind}")
    interface = md.coSimulation or md.modelExchange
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

    def mapped(var, factor: float = 1.0, offset: float = 0.0) -> Mapped:
        return Mapped(var.name, var.valueReference, var.type, factor, offset)

    def converted(key: tuple, var, unit: str | None, si: str, to_fmu: bool) -> Mapped:
        given = unit if unit is not None else (var.unit or var.declaredType and var.declaredType.unit or si)
        try:
            factor, offset = conversion(si, given) if to_fmu else conversion(given, si)
        except ValueError as exc:
            raise study.error(key, given, f"FMU variable {var.name!r}: {exc}") from None
        return mapped(var, factor, offset)

    parameters = {}
    for name in study.spec.uncertain:
        entry = spec.parameters.get(name)
        target = (entry.name if entry and entry.name else name)
        if entry is None and (target not in variables or variables[target].causality != "parameter"):
            continue   # not for this FMU (the other model's, or an error of the campaign's split)
        var = lookup((sec, "parameters", name, "name"), target, ("parameter",))
        parameters[name] = mapped(var, entry.scale if entry else 1.0, entry.offset if entry else 0.0)
    for name in spec.parameters:
        if name not in study.spec.uncertain:
            raise study.error((sec, "parameters", name), name,
                              f"not an uncertain parameter; uncertain: {sorted(study.spec.uncertain)}")
    fixed = {}
    for name, value in spec.params.items():
        var = lookup((sec, "params", name), name, ("parameter",))
        fixed[name] = (mapped(var), value)
    inputs, starts = {}, {}
    for name in spec.inputs:
        if name not in role.inputs and name not in role.starts:
            raise study.error((sec, "inputs", name), name,
                              f"not a drive input of the {sec} model; its inputs: "
                              f"{sorted({**role.inputs, **role.starts})}")
    for name, si in {**role.inputs, **role.starts}.items():
        entry = spec.inputs.get(name)
        target = entry.name if entry and entry.name else name
        if name in role.optional and entry is None and target not in variables:
            continue   # the FMU runs at its own speed
        causality = "parameter" if name in role.starts else "input"
        var = lookup((sec, "inputs", name), target, (causality,))
        (starts if name in role.starts else inputs)[name] = converted(
            (sec, "inputs", name, "unit"), var, entry.unit if entry else None, si, to_fmu=True)
    known = {**role.required, **role.per_sample, **{k: u for k, (u, _) in OPTIONAL_VARIABLES.items()}}
    for name in spec.outputs:
        if name not in known and name not in role.fed:
            raise study.error((sec, "outputs", name), name,
                              f"not a variable the {sec} FMU delivers; known: {sorted(known)}")
    outputs = {}
    for name, si in {**known, **{k: _SERIES[k] for k in role.fed if k in _SERIES}}.items():
        entry = spec.outputs.get(name)
        target = entry.name if entry and entry.name else name
        required = name in role.required or name in role.per_sample
        if entry is None and (name in role.fed or (not required and target not in variables)):
            continue
        var = lookup((sec, "outputs", name), target, ("output",) if name not in role.fed else
                     ("output", "input"))
        outputs[name] = converted((sec, "outputs", name, "unit"), var,
                                  entry.unit if entry else None, si, to_fmu=False)
    step = spec.step
    if step is not None:
        ratio = study.spec.dt / step
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise study.error((sec, "step"), step,
                              f"the study's dt = {study.spec.dt:g} s must be a whole multiple of it")
    tunable = {n: (mapped(v), _start(v)) for n, v in variables.items() if v.causality == "parameter"}
    return FmuSetup(path, md.guid, interface.modelIdentifier, parameters, fixed, inputs, outputs, step,
                    md.fmiVersion, starts, tuple(role.per_sample), tunable,
                    "co-simulation" if md.coSimulation else "model exchange",
                    md.numberOfContinuousStates, md.numberOfEventIndicators)


def _free(fmu, v3: bool) -> None:
    """Terminate and free an FMU instance, whatever state it is in; its library stays loaded (an FMU
    that embeds Python corrupts the heap when unloaded)."""
    free = fmu.fmi3FreeInstance if v3 else fmu.fmi2FreeInstance
    for call in (fmu.terminate, lambda: free(fmu.component)):
        try:
            call()
        except Exception:   # an FMU in an error state may refuse to terminate; it is freed anyway
            pass


class _Instance:
    """One instantiated co-simulation FMU (FMPy ``FMU2Slave`` or ``FMU3Slave``) with a logger that
    keeps its messages, and the few FMI calls the runner makes, with one signature for both versions."""

    def __init__(self, setup: FmuSetup) -> None:
        from fmpy import extract

        self.folder = tempfile.mkdtemp(prefix="bayesval_fmu_")
        weakref.finalize(self, shutil.rmtree, self.folder, True)
        extract(str(setup.path), self.folder)
        self.messages: list[str] = []
        self.v3 = setup.fmi_version.startswith("3")
        kwargs = dict(guid=setup.guid, unzipDirectory=self.folder, modelIdentifier=setup.model_identifier,
                      instanceName="bayesval")
        if self.v3:
            from fmpy.fmi3 import FMU3Slave

            def log3(env, status, category, message):
                self.messages.append((message or b"").decode("utf-8", "replace"))

            if setup.interface == "model exchange":
                from fmpy.fmi3 import FMU3Model

                self.fmu = FMU3Model(**kwargs)
                self.fmu.instantiate(loggingOn=True, logMessage=log3)
            else:
                self.fmu = FMU3Slave(**kwargs)
                self.fmu.instantiate(loggingOn=True, logMessage=log3)
            self._flags = [ctypes.c_bool(False) for _ in range(3)]
            self._last = ctypes.c_double(0.0)
        else:
            from fmpy.fmi2 import (
                FMU2Slave,
                calloc,
                fmi2CallbackAllocateMemoryTYPE,
                fmi2CallbackFreeMemoryTYPE,
                fmi2CallbackFunctions,
                fmi2CallbackLoggerTYPE,
                free,
            )

            def log2(env, instance, status, category, message):
                self.messages.append((message or b"").decode("utf-8", "replace"))

            self._callbacks = fmi2CallbackFunctions()
            self._callbacks.logger = fmi2CallbackLoggerTYPE(log2)
            self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            self.fmu = FMU2Slave(**kwargs)
            self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        self.used = False
        # freed before the interpreter exits: an FMU that embeds Python crashes if left to the garbage
        # collector during shutdown
        weakref.finalize(self, _free, self.fmu, self.v3)

    def set(self, mapped: list[Mapped], values: list) -> None:
        """Start values or inputs of any type (FMI 2.0 or 3.0 type names), one call per variable."""
        for m, v in zip(mapped, values, strict=True):
            kind = m.type
            if kind.startswith(("Real", "Float")):
                v = float(v)
            elif kind == "Boolean":
                v = bool(v)
            elif kind == "String":
                v = str(v)
            else:
                v = int(v)
                kind = ("Int64" if self.v3 else "Integer") if kind == "Enumeration" else kind
            getattr(self.fmu, f"set{kind}")([m.vr], [v])

    def initialize(self, stop: float) -> None:
        """Start the experiment at t = 0 and enter initialization mode."""
        if self.v3:
            self.fmu.enterInitializationMode(startTime=0.0, stopTime=stop)
        else:
            self.fmu.setupExperiment(startTime=0.0, stopTime=stop)
            self.fmu.enterInitializationMode()

    def get_reals(self, vrs: list[int]) -> list[float]:
        return self.fmu.getFloat64(vrs) if self.v3 else self.fmu.getReal(vrs)

    def set_reals(self, vr, n: int, buf) -> None:
        """Real inputs by ctypes arrays (no per-call conversion: this runs at every communication point)."""
        if self.v3:
            self.fmu.fmi3SetFloat64(self.fmu.component, vr, n, buf, n)
        else:
            self.fmu.fmi2SetReal(self.fmu.component, vr, n, buf)

    def get_into(self, vr, n: int, buf) -> None:
        if self.v3:
            self.fmu.fmi3GetFloat64(self.fmu.component, vr, n, buf, n)
        else:
            self.fmu.fmi2GetReal(self.fmu.component, vr, n, buf)

    def do_step(self, t: float, h: float) -> None:
        if self.v3:
            e, s, r = self._flags
            self.fmu.fmi3DoStep(self.fmu.component, t, h, True, ctypes.byref(e), ctypes.byref(s),
                                ctypes.byref(r), ctypes.byref(self._last))
        else:
            self.fmu.fmi2DoStep(self.fmu.component, t, h, 1)


class FmuRunner:
    """Runs samples through a study's FMU (picklable; the FMU is opened once per process, on the first
    run, and reset between samples)."""

    def __init__(self, setup: FmuSetup) -> None:
        self.setup = setup
        self.series = {k: m for k, m in setup.outputs.items() if k not in setup.per_sample}
        self._factor = np.array([m.factor for m in self.series.values()])
        self._offset = np.array([m.offset for m in self.series.values()])
        self._instance: _Instance | None = None

    def __getstate__(self):
        return {**self.__dict__, "_instance": None}

    def grid(self, t: np.ndarray) -> tuple[np.ndarray, int]:
        """The communication points [s] on the output grid ``t`` and the steps per grid interval."""
        step = self.setup.step
        sub = 1 if step is None else round((t[1] - t[0]) / step)
        return np.linspace(0.0, t[-1], sub * (t.size - 1) + 1), sub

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

    def run(self, starts: list[tuple[Mapped, object]], tc: np.ndarray, sub: int, u: np.ndarray,
            out: np.ndarray, per: np.ndarray) -> str:
        """One sample: start values ``starts`` (FMU units), inputs ``u`` (stage point, input) in FMU units
        on the RK4 stage grid of the communication points ``tc`` (:func:`~bayesval.vehicles.
        integration.stage_times`; a co-simulation FMU is given those at the communication points);
        fills ``out`` (series, grid point) and ``per`` (the per-sample outputs) in bayesval units;
        returns "" or the failure reason."""
        s = self.setup
        inst = self._open()
        n_in = len(s.inputs)
        self._vr_in = (ctypes.c_uint * n_in)(*[m.vr for m in s.inputs.values()])
        self._ubuf = (ctypes.c_double * n_in)()
        self._vr_out = (ctypes.c_uint * len(self.series))(*[m.vr for m in self.series.values()])
        self._buf = (ctypes.c_double * len(self.series))()
        where = [0.0]   # the time reached, for the message of a failure
        try:
            inst.initialize(float(tc[-1]))
            fixed = [*s.fixed.values(), *starts]
            inst.set([m for m, _ in fixed], [v for _, v in fixed])
            self._feed(inst, u[0])
            inst.fmu.exitInitializationMode()
            pvr = [s.outputs[k] for k in s.per_sample]
            raw = inst.get_reals([m.vr for m in pvr]) if pvr else []
            per[:] = [m.factor * v + m.offset for m, v in zip(pvr, raw, strict=True)]
            loop = self._exchange if s.interface == "model exchange" else self._cosimulate
            return loop(inst, tc, sub, u, out, where)
        except Exception as exc:
            k = int(round(where[0] / (tc[1] - tc[0]))) if tc.size > 1 else 0
            out[:, -(-k // sub):] = np.nan
            log = "; ".join(m for m in inst.messages if m) or str(exc)
            return f"FMU failed at t = {where[0]:.2f} s: {log}"

    def _feed(self, inst: _Instance, row: np.ndarray) -> None:
        self._ubuf[:] = row.tolist()
        inst.set_reals(self._vr_in, len(row), self._ubuf)

    def _record(self, inst: _Instance, out: np.ndarray, k: int, t: float) -> str:
        """The outputs now into column ``k`` of ``out``; "" or the reason of a non-finite one."""
        series = self.series
        inst.get_into(self._vr_out, len(series), self._buf)
        row = self._factor * np.frombuffer(self._buf, float) + self._offset
        if not np.isfinite(row).all():
            j = int(np.flatnonzero(~np.isfinite(row))[0])
            out[:, k:] = np.nan
            return f"FMU output {list(series.values())[j].name} is {row[j]} at t = {t:.2f} s"
        out[:, k] = row
        return ""

    def _cosimulate(self, inst, tc, sub, u, out, where) -> str:
        """Co-simulation: the FMU steps from one communication point to the next."""
        h = float(tc[1] - tc[0]) if tc.size > 1 else 0.0
        for k in range(tc.size):
            where[0] = float(tc[k])
            if k:
                inst.do_step(float(tc[k - 1]), h)
                self._feed(inst, u[2 * k])
            if k % sub == 0:
                reason = self._record(inst, out, k // sub, tc[k])
                if reason:
                    return reason
        return ""

    def _exchange(self, inst, tc, sub, u, out, where) -> str:
        """Model exchange: bayesval's classical RK4 at the communication step, the inputs set at each
        stage time (as the built-in models take them); an event indicator that changes sign at a
        step's end is an event, and an FMU that then asks to terminate fails the sample with its log."""
        fmu, s = inst.fmu, self.setup
        nx, nz = s.n_states, s.n_events
        bufs = [(ctypes.c_double * nx)() for _ in range(3)]
        x, xs, dx = (np.frombuffer(b, float) for b in bufs)
        zbuf = (ctypes.c_double * max(nz, 1))()
        if self._event(fmu):
            raise RuntimeError("the FMU terminated the simulation at initialization")
        fmu.enterContinuousTimeMode()
        fmu.getContinuousStates(bufs[0], nx)

        def slope(t: float, j: int, state) -> np.ndarray:
            fmu.setTime(t)
            self._feed(inst, u[j])
            fmu.setContinuousStates(state, nx)
            fmu.getContinuousStateDerivatives(bufs[2], nx)
            return dx.copy()

        def indicators() -> np.ndarray:
            if nz:
                fmu.getEventIndicators(zbuf, nz)
            return np.array(zbuf[:nz])

        z = indicators()
        for k in range(tc.size):
            t = where[0] = float(tc[k])
            k1 = slope(t, 2 * k, bufs[0])
            if k:
                _, terminate = fmu.completedIntegratorStep()
                z_new = indicators()
                if terminate or np.any(np.signbit(z_new) != np.signbit(z)):
                    fmu.enterEventMode()
                    if terminate or self._event(fmu):
                        raise RuntimeError("the FMU terminated the simulation")
                    fmu.enterContinuousTimeMode()
                    fmu.getContinuousStates(bufs[0], nx)
                    k1 = slope(t, 2 * k, bufs[0])
                    z_new = indicators()
                z = z_new
            if k % sub == 0:
                reason = self._record(inst, out, k // sub, t)
                if reason:
                    return reason
            if k == tc.size - 1:
                break
            h = float(tc[k + 1] - tc[k])
            mid = 0.5 * (tc[k] + tc[k + 1])
            xs[:] = x + 0.5 * h * k1
            k2 = slope(mid, 2 * k + 1, bufs[1])
            xs[:] = x + 0.5 * h * k2
            k3 = slope(mid, 2 * k + 1, bufs[1])
            xs[:] = x + h * k3
            k4 = slope(float(tc[k + 1]), 2 * k + 2, bufs[1])
            x[:] = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            if not np.isfinite(x).all():
                where[0] = float(tc[k + 1])
                out[:, -(-(k + 1) // sub):] = np.nan
                return f"FMU state became non-finite at t = {tc[k + 1]:.2f} s"
        return ""

    @staticmethod
    def _event(fmu) -> bool:
        """Update the discrete states until they settle (FMI 3.0 event mode); whether the FMU asks to
        terminate."""
        while True:
            update, terminate, *_ = fmu.updateDiscreteStates()
            if terminate:
                return True
            if not update:
                return False

    def run_all(self, n: int, starts, tc: np.ndarray, sub: int, u, n_t: int):
        """Every sample ``i`` with ``starts(i)`` and inputs ``u(i)``: (series (variable, sample, time),
        per-sample outputs (variable, sample), failed (sample,), reasons)."""
        out = np.full((len(self.series), n, n_t), np.nan)
        per = np.full((len(self.setup.per_sample), n), np.nan)
        failed = np.zeros(n, bool)
        reasons = [""] * n
        for i in range(n):
            reason = self.run(starts(i), tc, sub, u(i), out[:, i], per[:, i])
            if reason:
                failed[i] = True
                reasons[i] = reason
        return out, per, failed, reasons


class FmuReference:
    """A study's FMU as a :class:`~bayesval.vehicles.protocol.ReferenceModel` (picklable)."""

    def __init__(self, study: Study) -> None:
        self.setup = fmu_setup(study, REFERENCE)
        self.uncertain = frozenset(self.setup.parameters)
        self.runner = FmuRunner(self.setup)

    def simulate(self, samples: dict[str, np.ndarray], manoeuvre: Manoeuvre, dt: float) -> xr.Dataset:
        """Every sample through ``manoeuvre``, recorded on the grid of ``dt`` [s]."""
        s = self.setup
        if manoeuvre.closed_loop:
            # the FMU is steered from outside, step by step from a table: no driver closes its loop
            raise ParameterError("manoeuvre", manoeuvre.name,
                                 "is closed-loop (a driver steers the reference along a path) and an FMU "
                                 "reference takes its steer as an input: run it with the built-in "
                                 "reference, or give the FMU's own closed-loop runs as a recorded "
                                 "reference with a steer channel", str(s.path))
        t = manoeuvre.time_grid(dt)
        tc, sub = self.runner.grid(t)
        ts = stage_times(tc)
        feed = {"steer": np.asarray(manoeuvre.steer(ts), float),
                "vx_target": np.full(ts.size, float(manoeuvre.speed))}
        u = np.stack([m.factor * feed[k] + m.offset for k, m in s.inputs.items()], axis=1)
        n = len(next(iter(samples.values()))) if samples else 1
        columns = {k: np.asarray(samples[k], float) for k in s.parameters}

        def starts(i: int) -> list[tuple[Mapped, float]]:
            return [(m, m.factor * columns[k][i] + m.offset) for k, m in s.parameters.items()]

        out, per, failed, reasons = self.runner.run_all(n, starts, tc, sub, lambda i: u, t.size)
        data = {k: out[j] for j, k in enumerate(self.runner.series)}
        if "steer" not in data:   # the angle fed to the FMU
            data["steer"] = np.broadcast_to(feed["steer"][::2 * sub], (n, t.size)).copy()
        ds = make_dataset(t, data, model="fmu", failed=failed, failure_reason=reasons,
                          attrs={"manoeuvre": manoeuvre.name, "dt": float(dt), "fmu": s.path.name})
        ds.update({k: ("sample", per[j], {"units": "kg"}) for j, k in enumerate(s.per_sample)})
        ds.update({k: ("sample", np.asarray(v, float)) for k, v in samples.items()})
        return ds


def test_case_starts(study: Study) -> dict[str, dict[str, object]]:
    """The fixed FMU start values of the abstract model per test case, by FMU name: ``[abstract.params]``,
    then the test case's ``factors`` (× the ``[abstract.params]`` value, else × the FMU's start value)
    and ``overrides``; a name that is not an FMU parameter is an error naming the test case."""
    setup = fmu_setup(study, ABSTRACT)
    spec = study.spec.abstract
    params = ", ".join(sorted(setup.tunable))
    out = {}
    for i, tc in enumerate(study.spec.test_cases):
        starts: dict[str, object] = dict(spec.params)
        for kind, changes in (("factors", tc.factors), ("overrides", tc.overrides)):
            for name, value in changes.items():
                if name not in setup.tunable:
                    raise study.error(("test_cases", i, kind, name), value,
                                      f"test case {tc.name}: the abstract FMU has no parameter {name!r}; "
                                      f"its parameters: {params or 'none'}")
                if kind == "overrides":
                    starts[name] = value
                    continue
                base = spec.params.get(name, setup.tunable[name][1])
                if not isinstance(base, (int, float)) or isinstance(base, bool):
                    raise study.error(("test_cases", i, kind, name), value,
                                      f"test case {tc.name}: a factor multiplies the value in "
                                      f"[abstract.params], else the FMU's start value of {name}, and "
                                      "there is no number to multiply: give it in [abstract.params] or "
                                      "use overrides")
                starts[name] = float(base) * value
        out[tc.name] = starts
    return out


def _on_grid(values: np.ndarray, t: np.ndarray, tc: np.ndarray) -> np.ndarray:
    """(sample, ..., time) values on the grid ``t``, linearly interpolated to ``tc``."""
    if tc.size == t.size:
        return values
    flat = values.reshape(-1, t.size)
    return np.stack([np.interp(tc, t, row) for row in flat]).reshape(values.shape[:-1] + (tc.size,))


class FmuAbstract:
    """A study's abstract-model FMU for one test case as an
    :class:`~bayesval.vehicles.protocol.AbstractModel` (picklable): fixed start values ``starts`` (FMU
    name → value), the reference run's drive inputs fed (module docstring)."""

    def __init__(self, setup: FmuSetup, starts: dict[str, object], runner: FmuRunner | None = None) -> None:
        self.setup = setup
        self.uncertain = frozenset(setup.parameters)
        self.starts = [(setup.tunable[k][0], v) for k, v in starts.items()]
        self.runner = runner or FmuRunner(setup)

    def simulate(self, samples: dict[str, np.ndarray], manoeuvre: Manoeuvre, dt: float,
                 inputs: DriveInputs) -> xr.Dataset:
        """Every sample through ``manoeuvre`` driven by ``inputs``, on the grid of ``dt`` [s]."""
        s = self.setup
        t = manoeuvre.time_grid(dt)
        tc, sub = self.runner.grid(t)
        ts = stage_times(tc)
        n = inputs.n_samples
        # a closed-loop manoeuvre: the steer the reference's driver gave, per sample, on the stage grid
        # as the built-in abstract model takes it (cubic midpoints) where the FMU steps at dt
        if inputs.steer is None:
            steer = np.asarray(manoeuvre.steer(ts), float)
        elif sub == 1:
            steer = cubic_to_stage_grid(np.asarray(inputs.steer, float))
        else:
            steer = _on_grid(np.asarray(inputs.steer, float), t, ts)
        vx = _on_grid(np.asarray(inputs.vx, float), t, ts)
        fz = _on_grid(np.asarray(inputs.fz, float), t, ts)
        feed = {"steer": np.broadcast_to(steer, (n, ts.size)), "vx1": vx,
                **{f"fz_{a}": fz[:, j] for j, a in enumerate(AXLES)}}
        u = np.stack([m.factor * feed[k] + m.offset for k, m in s.inputs.items()], axis=2)
        per_sample = {"m_add1": inputs.m_add[:, 0], "m_add2": inputs.m_add[:, 1]}
        columns = {k: np.asarray(samples[k], float) for k in s.parameters}

        def starts(i: int) -> list[tuple[Mapped, object]]:
            return [*self.starts, *((m, m.factor * per_sample[k][i] + m.offset) for k, m in s.starts.items()),
                    *((m, m.factor * columns[k][i] + m.offset) for k, m in s.parameters.items())]

        out, _, failed, reasons = self.runner.run_all(n, starts, tc, sub, lambda i: u[i], t.size)
        data = {k: out[j] for j, k in enumerate(self.runner.series)}
        fed = {"steer": np.broadcast_to(steer[..., ::2 * sub], (n, t.size)), "vx1": inputs.vx,
               **{f"fz_{a}": inputs.fz[:, j] for j, a in enumerate(AXLES)}}
        lost = np.isnan(out[0]) if out.size else np.zeros((n, t.size), bool)
        for k, v in fed.items():
            data.setdefault(k, np.where(lost, np.nan, v))
        ds = make_dataset(t, data, model="abstract", failed=failed, failure_reason=reasons,
                          attrs={"manoeuvre": manoeuvre.name, "dt": float(dt), "fmu": s.path.name,
                                 "axle_loads": "inputs"})
        ds.update({k: ("sample", np.asarray(v, float), {"units": "kg"}) for k, v in per_sample.items()})
        return ds


def make_fmu_abstract_models(study: Study) -> dict[str, FmuAbstract]:
    """The abstract-model FMU of every test case, by name (one runner, so one FMU instance per process)."""
    setup = fmu_setup(study, ABSTRACT)
    runner = FmuRunner(setup)
    return {name: FmuAbstract(setup, starts, runner) for name, starts in test_case_starts(study).items()}
