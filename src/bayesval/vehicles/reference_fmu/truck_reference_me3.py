"""The FMI 3.0 model-exchange slave script of the reference FMU (pythonfmu3): the reference model's
state and right-hand side (:func:`~bayesval.vehicles.reference.kernel.rhs_nb`) for the importer's
integrator, which sets the inputs at every time it evaluates the derivatives.

The variables are those of :class:`~bayesval.vehicles.reference_fmu.slave.TruckReferenceSlave`, plus
the continuous states ``x0`` … ``x21`` (the built-in model's state vector) and their derivatives
``der_x0`` …; the event indicator is the roll margin ``roll_limit − max(|roll1|, |roll2|)`` [rad]: when
it crosses zero the FMU logs the roll-over at event mode and asks the importer to terminate.
"""

from xml.etree.ElementTree import Element

import numpy as np
from pythonfmu3 import Fmi3Initial, Fmi3SlaveBase, ModelExchange
from pythonfmu3.modelexchange import Fmi3UpdateDiscreteStatesResult

from bayesval.vehicles.reference.kernel import rhs_nb
from bayesval.vehicles.reference.layout import FAIL_REASONS, G_ROLL_LIMIT, GB, IPH1, IPH2, N_AUX, N_STATE
from bayesval.vehicles.reference_fmu.slave import TruckReferenceSlave

ROLLED_OVER = [code for code, text in FAIL_REASONS.items() if text.startswith("rolled over")][0]


class TruckReference(TruckReferenceSlave, Fmi3SlaveBase, ModelExchange):
    """The open tractor-semitrailer reference model (bayesval), FMI 3.0 model exchange."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._x = np.zeros(N_STATE)
        self._dx = np.zeros(N_STATE)
        for i in range(N_STATE):
            self.add_real(f"x{i}", "local", "continuous", description=f"state {i} of the reference model",
                          getter=lambda i=i: float(self._x[i]),
                          setter=lambda v, i=i: self._set_state(i, v), initial=Fmi3Initial.calculated)
            vr = self.vars[max(self.vars)].value_reference
            self.add_real(f"der_x{i}", "local", "continuous", derivative=vr,
                          getter=lambda i=i: float(self._dx[i]))
        self.roll_margin = 0.0
        self.add_real("roll_margin", "local", "continuous", unit="rad",
                      description="roll_limit - max(|roll1|, |roll2|): roll-over when it crosses zero",
                      getter=self._roll_margin)
        self.register_event_indicator(self.vars[max(self.vars)].value_reference)

    def to_xml(self, model_options=None) -> Element:
        """pythonfmu3's model description with the states, computed at initialization, among the
        ``InitialUnknown`` s (FMI 3.0 §2.4.8), before the event indicators."""
        root = super().to_xml(model_options)
        structure = root.find("ModelStructure")
        at = [i for i, child in enumerate(structure) if child.tag == "EventIndicator"][0]
        for i in range(N_STATE):
            vr = next(v.value_reference for v in self.vars.values() if v.name == f"x{i}")
            structure.insert(at + i, Element("InitialUnknown", valueReference=str(vr)))
        return root

    def _set_state(self, i: int, value: float) -> None:
        self._x[i] = value
        self._stale = not self._failed

    # the state vector as a whole (pythonfmu3 would look its variables up on every call)
    def set_continuous_states(self, values):
        self._x[:] = values
        self._stale = not self._failed

    def get_continuous_states(self):
        return self._x.tolist()

    def get_number_of_continuous_states(self) -> int:
        return N_STATE

    def exit_initialization_mode(self):
        super().exit_initialization_mode()
        self._aux = np.empty(N_AUX)

    def _roll_margin(self) -> float:
        if self._failed:
            return 1.0
        return float(self._p[GB + G_ROLL_LIMIT] - max(abs(self._x[IPH1]), abs(self._x[IPH2])))

    def get_continuous_state_derivatives(self):
        m = self._model
        rhs_nb(self._x, float(self.steer), float(self.vx_target), self._p, m._tp, m._flags, self._dx,
               self._aux)
        return self._dx.tolist()

    def get_event_indicators(self):
        return [self._roll_margin()]

    def update_discrete_states(self):
        if not self._failed and self._roll_margin() < 0.0:
            self.fail(f"{FAIL_REASONS[ROLLED_OVER]} at t = {self.time:.2f} s")
            return Fmi3UpdateDiscreteStatesResult(terminateSimulation=True)
        return Fmi3UpdateDiscreteStatesResult()

    def set_time(self, time: float):
        self.time = time
        self._stale = not self._failed
