"""The built-in abstract model (the single-track model, :mod:`bayesval.vehicles.single_track`) as a
co-simulation slave, independent of the FMI version (:class:`~bayesval.vehicles.fmu_export.SlaveCore`);
the scripts packed into the FMU that :func:`bayesval.vehicles.single_track_fmu.export_single_track_fmu`
builds mix it into pythonfmu's ``Fmi2Slave`` (``single_track_slave.py``) or pythonfmu3's ``Fmi3Slave``
(``single_track_slave3.py``).

Variables (SI units): parameters every field of :class:`~bayesval.vehicles.params.AbstractParams`
under its name (Table 5.1: ``m1``, ``Izz1``, ``l11``, ``Ccy11``, …, and the load sensitivities
``k11`` …) and the added masses ``m_add1``, ``m_add2`` [kg] (§4.2); inputs the reference run's drive
inputs ``steer`` [rad] (road-wheel angle), ``vx1`` [m/s] (tractor speed) and ``fz_11`` … ``fz_23`` [N]
(axle loads; those at t = 0 are the static loads of the load-dependent cornering coefficients); outputs
the series of :data:`bayesval.vehicles.single_track.OUTPUTS` (yaw rates, lateral accelerations,
articulation, axle positions).

Each ``doStep`` is one step of the built-in model's RK4 (:func:`~bayesval.vehicles.single_track.
advance_single`). RK4 needs the inputs at t + h/2 and t + h, after the communication point; the slave
extrapolates them through the last ``input_order + 1`` communication-point values (Lagrange, default
3), takes ``steer`` at t + h/2 from that polynomial and ``vx1``, its slope and the loads from the
piecewise-linear interpolant of the extrapolated grid values, as the built-in model does of the
reference run's (:func:`bayesval.vehicles.integration.stage_slopes`). Outputs read after new inputs
are set are recomputed at them. A step whose state becomes non-finite or jack-knifes returns an error
status with the reason in the log; the outputs are NaN from then on.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from bayesval.errors import ParameterError
from bayesval.vehicles.fmu_export import SlaveCore
from bayesval.vehicles.integration import lagrange_nb
from bayesval.vehicles.outputs import AXLES, OPTIONAL_VARIABLES, VARIABLES
from bayesval.vehicles.params import AbstractParams
from bayesval.vehicles.single_track import (
    _FAIL_REASONS,
    OUTPUTS,
    PARAM_NAMES,
    advance_single,
    kernel_params,
    static_axle_loads,
)

#: the drive inputs fed at communication points, in the order of the slave's input vector
INPUTS = ("steer", "vx1", *(f"fz_{a}" for a in AXLES))
_X_SHIFTED = (OUTPUTS.index("x_front_axle"), OUTPUTS.index("x_rear_axle"))


def _unit(name: str) -> str:
    """The SI unit of an AbstractParams field (Table 5.1)."""
    if name.startswith("Izz"):
        return "kg.m2"
    if name.startswith("Ccy"):
        return "1/rad"
    if name.startswith("k"):
        return "1"
    return "kg" if name.startswith("m") else "m"


@njit(cache=True, error_model="numpy")
def stage_inputs_nb(ts, values, m, t, h, u, steer, vx, dvx, fz, ahead, ahead2):
    """Push the inputs ``u`` (INPUTS order) at ``t`` [s] onto the history ``ts`` (k,), ``values``
    (len(INPUTS), k) of ``m`` points (a point at the same time is replaced; the oldest drops out) and
    write the inputs on the stage grid of one step of ``h`` [s] (``h`` = 0: at t only, first column):
    ``steer`` at t + h/2 and t + h and ``vx1``, ``fz`` at t + h by Lagrange extrapolation, ``vx1`` and
    ``fz`` at t + h/2 and ``dvx1/dt`` from the piecewise-linear interpolant of the grid values (as
    :func:`bayesval.vehicles.integration.stage_slopes`). ``ahead``, ``ahead2`` (len(INPUTS),) are
    scratch. Returns the new number of points."""
    k = ts.size
    if m > 0 and abs(ts[m - 1] - t) <= 1e-9 * max(1.0, abs(t)):   # the same communication point
        m -= 1
    elif m == k:
        for i in range(k - 1):
            ts[i] = ts[i + 1]
            values[:, i] = values[:, i + 1]
        m -= 1
    ts[m] = t
    values[:, m] = u
    m += 1
    step = h if h > 0 else (ts[m - 1] - ts[m - 2] if m > 1 else 0.0)
    prev = next_ = this = 0.0   # slopes of vx1 over the previous, this and the next interval
    if step > 0.0:
        lagrange_nb(ts, values, m, t + step, ahead)
        lagrange_nb(ts, values, m, t + 2.0 * step, ahead2)
        this = (ahead[1] - u[1]) / step
        next_ = (ahead2[1] - ahead[1]) / step
        prev = (u[1] - values[1, m - 2]) / (t - ts[m - 2]) if m > 1 else this
    steer[0] = u[0]
    vx[0] = u[1]
    dvx[0] = 0.5 * (prev + this)
    for c in range(5):
        fz[c, 0] = u[2 + c]
    if h > 0.0:
        lagrange_nb(ts, values[:1], m, t + 0.5 * h, ahead2)
        steer[1] = ahead2[0]
        steer[2] = ahead[0]
        vx[1] = 0.5 * (u[1] + ahead[1])
        vx[2] = ahead[1]
        dvx[1] = this
        dvx[2] = 0.5 * (this + next_)
        for c in range(5):
            fz[c, 1] = 0.5 * (u[2 + c] + ahead[2 + c])
            fz[c, 2] = ahead[2 + c]
    return m


class SingleTrackSlave(SlaveCore):
    """The single-track tractor-semitrailer model (bayesval's abstract model), one sample per instance."""

    author = "bayesval"
    description = ("Single-track tractor-semitrailer model (bayesval's abstract model, thesis section "
                   "3.2) driven by a reference run: one RK4 step of the built-in model per "
                   "communication step")
    license = "MIT"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_time()
        self.add_units()
        for name, value in AbstractParams().as_dict().items():
            setattr(self, name, float(value))
            self.add_real(name, "parameter", "fixed", unit=_unit(name))
        for name, text in (("m_add1", "tractor added mass (payload on the fifth wheel), section 4.2"),
                           ("m_add2", "semitrailer added mass (payload on its axles), section 4.2")):
            setattr(self, name, 0.0)
            self.add_real(name, "parameter", "fixed", unit="kg", description=text)
        self.input_order = 3
        self.add_other("integer", "input_order", "parameter", "fixed",
                       description="order 0..3 of the extrapolation of the inputs within a step")
        for name in INPUTS:
            setattr(self, name, 30.0 / 3.6 if name == "vx1" else 0.0)
            unit, text = VARIABLES[name]
            self.add_real(name, "input", "continuous", unit=unit, description=text,
                          setter=lambda value, name=name: self._set_input(name, value))
        self._y = dict.fromkeys(OUTPUTS, 0.0)
        for name in OUTPUTS:
            unit, text = {**VARIABLES, **OPTIONAL_VARIABLES}[name]
            self.add_real(name, "output", "continuous", unit=unit, description=text,
                          getter=lambda name=name: self._output(name))
        self._stale = False
        self._failed = True   # nothing to observe before initialization
        self._t = 0.0

    def _set_input(self, name: str, value: float) -> None:
        setattr(self, name, value)
        self._stale = not self._failed

    def _refresh(self) -> None:
        """The outputs at the inputs last set, if they changed since the outputs were computed."""
        if self._stale:
            self._stale = False
            self._observe(self._t, 0.0)

    def _output(self, name: str) -> float:
        self._refresh()
        return self._y[name]

    # ------------------------------------------------------------------------------ FMI calls
    def exit_initialization_mode(self):
        try:
            params = AbstractParams().with_overrides(source="FMU parameters",
                                                     **{k: float(getattr(self, k)) for k in PARAM_NAMES})
        except ParameterError as exc:
            self.fail(str(exc))
            raise
        ma = np.array([float(self.m_add1), float(self.m_add2)])
        masses = np.array([params.m1, params.m2]) + ma
        if np.any(masses <= 0):
            message = f"m1 + m_add1 and m2 + m_add2 must be > 0; got {masses[0]}, {masses[1]}"
            self.fail(message)
            raise ParameterError("m_add", list(ma), message, "FMU parameters")
        cols = np.array([[getattr(params, n) for n in PARAM_NAMES]], dtype=float)
        fz = np.array([[float(getattr(self, f"fz_{a}")) for a in AXLES]])
        self._p = np.ascontiguousarray(kernel_params(cols, ma[None, :], fz_static=fz,
                                                     fz0=static_axle_loads(params))[0])
        self._ma = ma
        self._x = np.zeros(7)
        points = max(0, min(int(self.input_order), 3)) + 1
        self._ht = np.zeros(points)                     # history of the inputs: times [s] …
        self._hv = np.zeros((len(INPUTS), points))      # … and values, the last self._m points
        self._m = 0
        n_in = len(INPUTS)
        self._stage = {"u": np.zeros(n_in), "steer": np.zeros(3), "vx": np.zeros(3), "dvx": np.zeros(3),
                       "fz": np.zeros((5, 3)), "a": np.zeros(n_in), "b": np.zeros(n_in)}
        self._out = np.empty((len(OUTPUTS), 1, 2))
        self._failed = False
        self._stale = False
        self._t = 0.0
        self._observe(0.0, 0.0)

    def _observe(self, t: float, h: float) -> int:
        """Outputs at the current state (``h`` = 0) or after one step of ``h`` [s]; the failure code."""
        st = self._stage
        for i, name in enumerate(INPUTS):
            st["u"][i] = getattr(self, name)
        self._m = stage_inputs_nb(self._ht, self._hv, self._m, t, h, st["u"], st["steer"], st["vx"],
                                  st["dvx"], st["fz"], st["a"], st["b"])
        n_t = 1 if h == 0.0 else 2
        code, _ = advance_single(self._x, h if h > 0 else 1.0, n_t, self._p, st["steer"][:2 * n_t - 1],
                                 st["vx"][:2 * n_t - 1], st["dvx"][:2 * n_t - 1],
                                 np.ascontiguousarray(st["fz"][:, :2 * n_t - 1]), self._ma, self._out)
        column = self._out[:, 0, n_t - 1]
        for j in _X_SHIFTED:   # the moved CoG starts at the origin; the unladen one does in the reference
            column[j] -= self._p[16]
        for name, value in zip(OUTPUTS, column, strict=True):
            self._y[name] = float(value)
        return code

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._failed:
            self.fail("the model failed at an earlier step")
            return False
        code = self._observe(current_time, step_size)
        self._t = current_time + step_size
        self._stale = False
        if code != 0 or not all(np.isfinite(v) for v in self._y.values()):
            self._failed = True
            self._y = dict.fromkeys(OUTPUTS, float("nan"))
            reason = _FAIL_REASONS.get(code, "non-finite output")
            self.fail(f"{reason} at t = {self._t:.2f} s")
            return False
        return True
