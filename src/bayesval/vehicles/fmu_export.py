"""Exporting bayesval's models as co-simulation FMUs: what they need of pythonfmu (FMI 2.0) and
pythonfmu3 (FMI 3.0), behind one interface, so that each model's co-simulation slave is written once
(:class:`SlaveCore`) and exported in either version.

:class:`SlaveCore` is mixed into ``pythonfmu.Fmi2Slave`` or ``pythonfmu3.Fmi3Slave`` by the slave
script with an :class:`Api` (:func:`fmi2_api`, :func:`fmi3_api`); it registers variables with their units
(FMI 2.0: ``UnitDefinitions`` added to the model description and outputs listed as
``InitialUnknowns``, §2.2.8; FMI 3.0: pythonfmu3's units and the independent variable ``time``) and
logs errors with the version's status. :func:`build_fmu` packs a slave script with the version's
builder.
"""

from __future__ import annotations

import contextlib
import functools
import io
import logging
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement

#: SI base-unit exponents of the units the slaves declare
BASE_UNITS = {"rad": {"rad": 1}, "m/s": {"m": 1, "s": -1}, "rad/s": {"rad": 1, "s": -1},
              "m/s^2": {"m": 1, "s": -2}, "m": {"m": 1}, "N": {"kg": 1, "m": 1, "s": -2},
              "kg": {"kg": 1}, "1": {}, "1/rad": {"rad": -1}, "kg.m2": {"kg": 1, "m": 2}}


@dataclass(frozen=True)
class Api:
    """One FMI version's variable classes and enumerations (pythonfmu or pythonfmu3)."""

    version: str
    real: type
    boolean: type
    integer: type
    causality: type
    variability: type
    status: type


@functools.cache
def fmi2_api() -> Api:
    """pythonfmu's variable classes and enumerations (FMI 2.0)."""
    from pythonfmu import Boolean, Fmi2Causality, Fmi2Variability, Integer, Real
    from pythonfmu.enums import Fmi2Status

    class UnitReal(Real):
        """A pythonfmu ``Real`` that declares its unit."""

        def __init__(self, name: str, unit: str | None = None, **kwargs):
            super().__init__(name, **kwargs)
            self.unit = unit

        def to_xml(self) -> Element:
            node = super().to_xml()
            if self.unit:
                node.find("Real").set("unit", self.unit)
            return node

    return Api("2.0", UnitReal, Boolean, Integer, Fmi2Causality, Fmi2Variability, Fmi2Status)


@functools.cache
def fmi3_api() -> Api:
    """pythonfmu3's variable classes and enumerations (FMI 3.0)."""
    from pythonfmu3 import Boolean, Float64, Fmi3Causality, Fmi3Status, Fmi3Variability, Int32

    return Api("3.0", Float64, Boolean, Int32, Fmi3Causality, Fmi3Variability, Fmi3Status)


class SlaveCore:
    """Version-independent helpers of a slave, mixed into pythonfmu's ``Fmi2Slave`` or pythonfmu3's
    ``Fmi3Slave``; the version follows from that base class (pythonfmu instantiates a class built
    from the slave class's bases, so the script's class body must stay empty)."""

    @property
    def api(self) -> Api:
        fmi3 = any(c.__module__.split(".")[0] == "pythonfmu3" for c in type(self).__mro__)
        return fmi3_api() if fmi3 else fmi2_api()

    def add_real(self, name: str, causality: str, variability: str, unit: str | None = None,
                 description: str | None = None, **kwargs) -> None:
        """Register a real variable [unit] of the given causality and variability names."""
        api = self.api
        self.register_variable(api.real(name, unit=unit, causality=getattr(api.causality, causality),
                                        variability=getattr(api.variability, variability),
                                        description=description, **kwargs))

    def add_other(self, kind: str, name: str, causality: str, variability: str,
                  description: str | None = None) -> None:
        """Register a ``"boolean"`` or ``"integer"`` variable."""
        self.register_variable(getattr(self.api, kind)(name, causality=getattr(self.api.causality, causality),
                                                       variability=getattr(self.api.variability, variability),
                                                       description=description))

    def add_time(self) -> None:
        """FMI 3.0's independent variable ``time`` [s] (FMI 2.0 has none)."""
        if self.api.version.startswith("3"):
            self.time = 0.0
            self.register_variable(self.api.real("time", unit="s", causality=self.api.causality.independent,
                                                 variability=self.api.variability.continuous))

    def add_units(self) -> None:
        """FMI 3.0: declare :data:`BASE_UNITS` (FMI 2.0: done in :meth:`to_xml`)."""
        if self.api.version.startswith("3"):
            from pythonfmu3 import Unit

            self.register_units([Unit(name, **exponents) for name, exponents in
                                 {**BASE_UNITS, "s": {"s": 1}}.items()])

    # outputs: the slave keeps them in ``self._y`` (name -> value) and brings them up to date in
    # ``self._refresh()``; a read of outputs only is answered from there in one call
    def _outputs_by_vr(self) -> dict[int, str]:
        table = self.__dict__.get("_vr_names")
        if table is None:
            table = self._vr_names = {v.value_reference: v.name for v in self.vars.values()
                                      if v.name in self._y}
        return table

    def _read(self, vrs, slow):
        names = self._outputs_by_vr()
        if not all(vr in names for vr in vrs):
            return slow(vrs)
        self._refresh()
        y = self._y
        return [y[names[vr]] for vr in vrs]

    def get_real(self, vrs):
        return self._read(vrs, super().get_real)

    def get_float64(self, vrs):
        return self._read(vrs, super().get_float64)

    def fail(self, message: str) -> None:
        self.log(message, self.api.status.error)

    def to_xml(self, model_options=None) -> Element:
        """The model description; FMI 2.0: with ``UnitDefinitions`` and the outputs as
        ``InitialUnknowns`` (outputs with initial "calculated"), which pythonfmu leaves out."""
        root = super().to_xml(model_options or {})
        if self.api.version.startswith("3"):
            return root
        structure = root.find("ModelStructure")
        initial = SubElement(structure, "InitialUnknowns")
        for unknown in structure.find("Outputs"):
            SubElement(initial, "Unknown", index=unknown.get("index"))
        units = Element("UnitDefinitions")
        for name, exponents in BASE_UNITS.items():
            SubElement(SubElement(units, "Unit", name=name), "BaseUnit",
                       {k: str(v) for k, v in exponents.items()})
        at = [i for i, child in enumerate(root) if child.tag == "CoSimulation"][0] + 1
        root.insert(at, units)
        return root



def build_fmu(scripts: dict[int, Path], out: str | Path, fmi_version: int = 2) -> Path:
    """Pack the slave script of ``fmi_version`` (2: pythonfmu, 3: pythonfmu3) into the FMU ``out``
    (a ``.fmu`` file; its folder is created); returns it."""
    from bayesval.errors import ParameterError

    if fmi_version not in scripts:
        raise ParameterError("--fmi-version", fmi_version, f"choose one of {sorted(scripts)}", "export-fmu")
    out = Path(out)
    if out.suffix.lower() != ".fmu":
        raise ParameterError("--out", str(out), "the FMU file name must end in .fmu", "export-fmu")
    if fmi_version == 3:
        from pythonfmu3 import FmuBuilder
    else:
        from pythonfmu import FmuBuilder
    out.parent.mkdir(parents=True, exist_ok=True)
    # the builders log every file they pack; both write <model identifier>.fmu into a folder
    with contextlib.redirect_stdout(io.StringIO()), tempfile.TemporaryDirectory() as folder:
        logging.getLogger("pythonfmu").setLevel(logging.WARNING)
        logging.getLogger("pythonfmu3").setLevel(logging.WARNING)
        built = FmuBuilder.build_FMU(scripts[fmi_version], dest=folder, needsExecutionTool="true")
        shutil.move(str(built), out)
    return out


#: references to each slave script's namespace (:func:`pin_namespace`)
_PINNED: list[dict] = []


def pin_namespace(namespace: dict, count: int = 100_000) -> None:
    """Hold ``count`` references to a slave script's module namespace. pythonfmu's loader releases one
    reference to it that it does not own each time it instantiates the FMU (``findClass``); a script
    whose namespace few functions refer to is freed by the second instance in a process and the
    importer crashes."""
    _PINNED.extend([namespace] * count)
