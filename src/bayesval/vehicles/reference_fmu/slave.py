"""The open reference model as a co-simulation slave, independent of the FMI version
(:class:`~bayesval.vehicles.fmu_export.SlaveCore`); the scripts packed into the FMU that
:func:`bayesval.vehicles.reference_fmu.export_reference_fmu` builds mix it into pythonfmu's
``Fmi2Slave`` (``truck_reference_slave.py``) or pythonfmu3's ``Fmi3Slave`` (``truck_reference_slave3.py``).

Variables (SI units): parameters ``payload_fraction`` [-] and every field of
:class:`~bayesval.vehicles.reference_params.ReferenceParams` (``mu_road``, ``payload_cog_height``,
``payload_position``, masses, geometry, …; the three reduction switches as Booleans); inputs
``steer`` [rad] (road-wheel angle) and ``vx_target`` [m/s] (speed controller target); outputs the
time series of :data:`bayesval.vehicles.reference.layout.TIME_VARS` but ``steer``, the static axle
loads ``fz_11`` … ``fz_23`` [N] and the added masses ``m_add1``, ``m_add2`` [kg] (§4.2).

Each ``doStep`` is one step of the built-in model's RK4 (:func:`~bayesval.vehicles.reference.stepping.
advance_nb`). RK4 needs δ at t + h/2 and t + h, after the communication point; the slave
reconstructs them by Lagrange extrapolation through the last ``input_order + 1`` communication-point
values of ``steer`` (default 3: exact for the cubic ramps of the manoeuvres; 0: zero-order hold).
``vx_target`` is held over the step. Outputs read after a new ``steer`` is set are recomputed at that
angle (the lateral accelerations feed through from it); read right after ``doStep`` they are at the
extrapolated angle. A step whose state becomes non-finite or rolls over returns
an error status with the reason in the log; the outputs are NaN from then on.
"""

from __future__ import annotations

import numpy as np

from bayesval.vehicles.fmu_export import SlaveCore
from bayesval.vehicles.integration import lagrange_nb
from bayesval.vehicles.outputs import AXLES
from bayesval.vehicles.reference.layout import (
    A_FZ,
    AB,
    FAIL_REASONS,
    N_EVENTS,
    N_OUT,
    NA,
    TIME_VARS,
)
from bayesval.vehicles.reference.model import ReferenceModel
from bayesval.vehicles.reference.stepping import advance_nb
from bayesval.vehicles.reference_params import ReferenceParams

#: the outputs of the slave: name -> (unit, description)
OUTPUTS = {**{k: v for k, v in TIME_VARS.items() if k != "steer"},
           **{f"fz_{a}": ("N", f"static normal force on axle {a} (sum of its wheels)") for a in AXLES},
           "m_add1": ("kg", "tractor added mass (payload on the fifth wheel), section 4.2"),
           "m_add2": ("kg", "semitrailer added mass (payload on the semitrailer axles), section 4.2")}

_TIME_INDEX = {k: i for i, k in enumerate(TIME_VARS)}
#: the time series the slave outputs and their rows in the kernel's output array
_SERIES = tuple(k for k in TIME_VARS if k != "steer")
_SERIES_ROWS = np.array([_TIME_INDEX[k] for k in _SERIES])
_SWITCHES = ("rigid_roll", "linear_tyres", "small_angle_slip")


class TruckReferenceSlave(SlaveCore):
    """The open tractor-semitrailer reference model (bayesval), one sample per instance."""

    author = "bayesval"
    description = ("Open two-track tractor-semitrailer reference model with roll (bayesval): one RK4 "
                   "step of the built-in model per communication step")
    license = "MIT"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        defaults = ReferenceParams().as_dict()
        self.add_time()
        self.add_units()
        self.payload_fraction = 0.0
        self.add_real("payload_fraction", "parameter", "tunable", unit="1",
                      description="payload fraction p: p * payload_max on the semitrailer")
        for name, value in defaults.items():
            setattr(self, name, value)
            if isinstance(value, bool):
                self.add_other("boolean", name, "parameter", "fixed")
            else:
                self.add_real(name, "parameter", "fixed")
        self.input_order = 3
        self.add_other("integer", "input_order", "parameter", "fixed",
                       description="order 0..3 of the extrapolation of steer within a step")
        self.steer = 0.0
        self.vx_target = 30.0 / 3.6
        self.add_real("steer", "input", "continuous", unit="rad", setter=self._set_steer,
                      description="road-wheel steering angle delta")
        self.add_real("vx_target", "input", "continuous", unit="m/s",
                      description="target speed of the speed controller")
        self._y = {name: 0.0 for name in OUTPUTS}
        for name, (unit, text) in OUTPUTS.items():
            self.add_real(name, "output", "continuous", unit=unit, description=text,
                          getter=lambda name=name: self._output(name))
        self._stale = False
        self._failed = True   # nothing to observe before initialization

    def _set_steer(self, value: float) -> None:
        """A new road-wheel angle: the outputs that feed through from it are recomputed when read."""
        self.steer = value
        self._stale = not self._failed

    def _refresh(self) -> None:
        """The outputs at the inputs last set, if they changed since the outputs were computed."""
        if self._stale:
            self._stale = False
            self._observe(np.full(1, float(self.steer)))

    def _output(self, name: str) -> float:
        self._refresh()
        return self._y[name]

    # ------------------------------------------------------------------------------ FMI calls
    def exit_initialization_mode(self):
        names = ReferenceParams().as_dict()
        values = {k: (bool(getattr(self, k)) if k in _SWITCHES else float(getattr(self, k))) for k in names}
        model = ReferenceModel(ReferenceParams().with_overrides(**values))
        P, per_sample = model.sample_parameters({
            "payload_fraction": np.array([float(self.payload_fraction)]),
            **{k: np.array([values[k]]) for k in ("mu_road", "payload_cog_height", "payload_position")}})
        self._model = model
        self._p = np.ascontiguousarray(P[0])
        self._x = model.initial_state(P, float(self.vx_target))[0].copy()
        points = max(0, min(int(self.input_order), 3)) + 1
        self._ht = np.zeros(points)          # the last self._m communication points [s] …
        self._hu = np.zeros((1, points))     # … and the steer angles there [rad]
        self._m = 0
        self._steer_half = np.zeros(3)
        self._out = np.empty((N_OUT, 1, 2))
        self._events = np.full((1, N_EVENTS), -1, np.int64)
        self._failed = False
        self._stale = False
        for j, a in enumerate(AXLES):
            self._y[f"fz_{a}"] = float(self._p[AB + j * NA + A_FZ])
        self._y["m_add1"] = float(per_sample["m_add1"][0])
        self._y["m_add2"] = float(per_sample["m_add2"][0])
        self._observe(np.full(1, float(self.steer)))

    def _observe(self, steer_half: np.ndarray) -> tuple[int, int]:
        """Outputs at the current state (one grid point) or after one step (three stage values)."""
        n_t = (steer_half.size + 1) // 2
        code, step = advance_nb(self._x, self._dt if n_t > 1 else 1.0, n_t, self._p, steer_half,
                                float(self.vx_target), self._model._tp, self._model._flags,
                                self._model._geo, self._out, self._events)
        self._y.update(zip(_SERIES, self._out[_SERIES_ROWS, 0, n_t - 1].tolist(), strict=True))
        return code, step

    _dt = 0.0

    def _stage_steer(self, t: float, h: float) -> np.ndarray:
        """δ at t, t + h/2, t + h: the value at t and its Lagrange extrapolation through the last
        ``input_order + 1`` communication points."""
        ts, us, m = self._ht, self._hu, self._m
        if m and ts[m - 1] == t:   # the same communication point: its new value
            m -= 1
        elif m == ts.size:
            ts[:-1] = ts[1:]
            us[0, :-1] = us[0, 1:]
            m -= 1
        ts[m] = t
        us[0, m] = float(self.steer)
        self._m = m = m + 1
        out = self._steer_half
        out[0] = us[0, m - 1]
        lagrange_nb(ts, us, m, t + 0.5 * h, out[1:2])
        lagrange_nb(ts, us, m, t + h, out[2:3])
        return out

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._failed:
            self.fail("the model failed at an earlier step")
            return False
        steer_half = self._stage_steer(current_time, step_size)
        self._dt = step_size
        code, _ = self._observe(steer_half)
        self._stale = False
        if code != 0 or not np.isfinite(self._out[_SERIES_ROWS, 0, 1]).all():
            self._failed = True
            for name in _TIME_INDEX:
                if name != "steer":
                    self._y[name] = float("nan")
            for a in AXLES:
                self._y[f"fz_{a}"] = float("nan")
            reason = FAIL_REASONS.get(code, "non-finite output")
            self.fail(f"{reason} at t = {current_time + step_size:.2f} s")
            return False
        return True
