"""The reference model's Python side: sample checks, initial state, simulation and the right-hand
side for adaptive integrators (see :mod:`bayesval.vehicles.reference`)."""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from bayesval.errors import ParameterError
from bayesval.manoeuvres import Manoeuvre
from bayesval.vehicles.integration import steer_on_stage_grid
from bayesval.vehicles.outputs import AXLE_GROUPS, AXLES, DEFAULT_DT, make_dataset
from bayesval.vehicles.params import G
from bayesval.vehicles.reference.kernel import rhs_nb, simulate_batch_nb, simulate_closed_loop_nb
from bayesval.vehicles.reference.layout import (
    A_FZ,
    AB,
    EV_SATURATED1,
    EV_SATURATED2,
    EV_WHEEL_LIFT,
    FAIL_REASONS,
    G_DRAG,
    G_KSPEED,
    G_MTOT,
    GB,
    IU1,
    N_AUX,
    N_EVENTS,
    N_OUT,
    N_STATE,
    N_STATE_CL,
    NA,
    ROLLED_OVER,
    TIME_VARS,
)
from bayesval.vehicles.reference.packing import driver_inputs, parameter_rows
from bayesval.vehicles.reference.validity import assess
from bayesval.vehicles.reference_params import ReferenceParams


class ReferenceModel:
    """Open reference tractor-semitrailer model (fulfils :class:`bayesval.vehicles.protocol.ReferenceModel`).

    Per-sample parameters (``uncertain``, :data:`SAMPLE_PARAMETERS`): ``payload_fraction`` p ∈ [0, 1]
    (0–24 t on the semitrailer), ``mu_road`` [-], ``payload_cog_height`` [m], ``payload_position``
    [m behind the king pin], ``cornering_stiffness_scale`` [-] (every tyre's cornering stiffness times
    this factor: a tyre set's manufacturing spread), ``speed`` [m/s] (the manoeuvre's target speed) and
    ``lc12`` [m] (fifth wheel behind O1, the abstract model's parameter of the same name); names not
    given take the value of ``params`` (``speed``: the manoeuvre's, ``cornering_stiffness_scale``: 1).
    """

    uncertain: frozenset[str] = frozenset({"payload_fraction", "mu_road", "payload_cog_height",
                                           "payload_position", "cornering_stiffness_scale", "speed",
                                           "lc12"})

    def __init__(self, params: ReferenceParams | None = None) -> None:
        self.params = params or ReferenceParams()
        self._tp = self.params.tyre.packed()
        self._lky = self.params.ky_scales()
        p = self.params
        self._flags = np.array([p.rigid_roll, p.linear_tyres, p.small_angle_slip], dtype=np.int64)
        self._geo = np.array([p.l11, p.lc12, p.lc21, p.l23])

    # ---------------------------------------------------------------------------- sample handling
    def _check_samples(self, samples: dict[str, np.ndarray], speed: float = math.nan
                       ) -> dict[str, np.ndarray]:
        if not isinstance(samples, dict) or not samples:
            raise ParameterError("samples", samples, f"need a dict with some of {sorted(self.uncertain)}")
        out: dict[str, np.ndarray] = {}
        n = None
        for name, values in samples.items():
            if name not in self.uncertain:
                raise ParameterError(name, values,
                                     f"unknown sample parameter; known: {sorted(self.uncertain)}", "samples")
            a = np.atleast_1d(np.asarray(values, dtype=float))
            if a.ndim != 1 or a.size == 0:
                raise ParameterError(name, values, "must be a non-empty 1-D array", "samples")
            if n is not None and a.size != n:
                raise ParameterError(name, a.size, f"length differs from the other samples ({n})", "samples")
            n = a.size
            bad = np.flatnonzero(~np.isfinite(a))
            if bad.size:
                raise ParameterError(f"{name}[{bad[0]}]", a[bad[0]], "must be finite", "samples")
            out[name] = a
        p = self.params
        limits = {"payload_fraction": (0.0, 1.0, "must lie in [0, 1]"),
                  "mu_road": (1e-3, math.inf, "must be > 0"),
                  "payload_cog_height": (1e-3, math.inf, "must be > 0 [m]"),
                  "payload_position": (0.0, p.lc21 + p.l22 - 1e-3,
                                       f"must lie in [0, {p.lc21 + p.l22}) m behind the king pin"),
                  "cornering_stiffness_scale": (1e-3, math.inf, "must be > 0"),
                  "speed": (1e-3, math.inf, "must be > 0 [m/s]"),
                  "lc12": (1e-3, p.l12 - 1e-3, f"must lie in (0, {p.l12}) m: behind O1, ahead of the "
                           "drive axle")}
        for name, a in out.items():
            lo, hi, why = limits[name]
            bad = np.flatnonzero((a < lo) | (a > hi))
            if bad.size:
                raise ParameterError(f"{name}[{bad[0]}]", float(a[bad[0]]), why, "samples")
        defaults = {"payload_fraction": 0.0, "cornering_stiffness_scale": 1.0, "speed": speed}
        for name in self.uncertain:
            if name not in out:
                out[name] = np.full(n, float(defaults[name] if name in defaults else getattr(p, name)))
        return out

    def sample_parameters(self, samples: dict[str, np.ndarray], speed: float = math.nan
                          ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Per-sample parameter matrix (n, NP) for the compiled kernel, and per-sample outputs;
        ``speed`` [m/s] is the target speed of samples that do not give one (the manoeuvre's)."""
        return parameter_rows(self.params, self._lky, self._check_samples(samples, speed))

    def initial_state(self, P: np.ndarray, vref) -> np.ndarray:
        """Straight running at the P controller's equilibrium speed (drive force = resistances);
        ``vref`` [m/s]: the target speed, one for all samples or one per sample."""
        n = P.shape[0]
        p = self.params
        w = P[:, GB + G_MTOT] * G
        kgain = P[:, GB + G_KSPEED] * P[:, GB + G_MTOT]
        u = np.broadcast_to(np.asarray(vref, float), (n,)).copy()
        if p.speed_gain > 0:
            for _ in range(20):
                u = vref - (p.rolling_resistance * w + P[:, GB + G_DRAG] * u * u) / kgain
        x0 = np.zeros((n, N_STATE))
        x0[:, IU1] = u
        return x0

    # ---------------------------------------------------------------------------- simulation
    def simulate(self, samples: dict[str, np.ndarray], manoeuvre: Manoeuvre,
                 dt: float = DEFAULT_DT) -> xr.Dataset:
        """Simulate every sample of ``samples`` through ``manoeuvre`` on the grid of ``dt`` [s]."""
        t = manoeuvre.time_grid(dt)
        P, per_sample = self.sample_parameters(samples, float(manoeuvre.speed))
        vref = np.ascontiguousarray(per_sample["speed"])
        n = P.shape[0]
        x0 = self.initial_state(P, vref)
        out = np.empty((N_OUT, n, t.size))
        fail_code = np.zeros(n, np.int64)
        fail_step = np.full(n, -1, np.int64)
        events = np.full((n, N_EVENTS), -1, np.int64)
        if manoeuvre.closed_loop:
            # the driver in the loop; its integral steer starts at 0 (straight running)
            x0 = np.concatenate([x0, np.zeros((n, N_STATE_CL - N_STATE))], axis=1)
            path, driver = driver_inputs(self.params, manoeuvre)
            simulate_closed_loop_nb(P, x0, path, float(dt), vref, self._tp, self._flags,
                                    np.concatenate([self._geo, driver]), out, fail_code, fail_step, events)
        else:
            # the stage grid as linspace: integration.stage_times(t) differs from it in the last bit at
            # some midpoints, which would move the reference's numbers (and tiny d by ~1e-9 relative)
            steer_half = steer_on_stage_grid(manoeuvre, np.linspace(0.0, t[-1], 2 * (t.size - 1) + 1))
            simulate_batch_nb(P, x0, steer_half, float(dt), vref, self._tp, self._flags,
                              self._geo, out, fail_code, fail_step, events)
        fail_time = fail_step * float(dt)
        lift_step = events[:, EV_WHEEL_LIFT]
        lift_time = np.where(lift_step >= 0, lift_step * float(dt), np.nan)
        data = {name: out[k] for k, name in enumerate(TIME_VARS)}
        after_failure = np.isnan(out[0])
        for j, a in enumerate(AXLES):
            data[f"fz_{a}"] = np.where(after_failure, np.nan, P[:, AB + j * NA + A_FZ][:, None])
        failed = fail_code != 0
        reasons = [f"{FAIL_REASONS[c]} at t = {ft:.2f} s" if c else ""
                   for c, ft in zip(fail_code, fail_time, strict=True)]
        ds = make_dataset(t, data, model="reference", extra_units=TIME_VARS, failed=failed,
                          failure_reason=reasons,
                          attrs={"manoeuvre": manoeuvre.name, "dt": float(dt),
                                 **{k: (int(v) if isinstance(v, bool) else v)
                                    for k, v in self.params.as_dict().items()}})
        units = {"m_add1": "kg", "m_add2": "kg", "payload_mass": "kg", "fz_fifth_wheel": "N",
                 "payload_fraction": "1", "mu_road": "1", "payload_cog_height": "m",
                 "payload_position": "m", "cornering_stiffness_scale": "1", "speed": "m/s", "lc12": "m",
                 **{f"ccy_{a}": "1/rad" for a in AXLES}}
        # one update: assigning variables one by one re-aligns the Dataset every time
        ds.update({name: ("sample", np.asarray(values, float), {"units": units[name]})
                   for name, values in per_sample.items()})
        validity = assess(t, {g: data[f"ltr_{g}"] for g in AXLE_GROUPS}, data["articulation"],
                          np.where(fail_code == ROLLED_OVER, fail_step, -1),
                          events[:, [EV_SATURATED1, EV_SATURATED2]], self.params.roll_limit)
        ds.update({"wheel_lift_time": ("sample", lift_time, {
            "units": "s", "long_name": "first time a wheel lifted (load clamped at 0), NaN if never"}),
            **validity.variables()})
        return ds

    # ---------------------------------------------------------------------------- for solve_ivp
    def rhs_callable(self, sample: dict[str, float], manoeuvre: Manoeuvre):
        """Per-sample right-hand side ``f(t, x)`` and initial state, the same compiled physics as
        :meth:`simulate` (for adaptive reference integrations, e.g. ``scipy.integrate.solve_ivp``);
        open-loop manoeuvres only (a closed-loop run's driver is part of :meth:`simulate`'s kernel)."""
        if manoeuvre.closed_loop:
            raise ParameterError("manoeuvre", manoeuvre.name, "is closed-loop: its steer comes from the "
                                 "driver inside simulate(); rhs_callable takes an open-loop steer input")
        P, per_sample = self.sample_parameters({k: np.atleast_1d(v) for k, v in sample.items()},
                                               float(manoeuvre.speed))
        row = np.ascontiguousarray(P[0])
        vref = float(per_sample["speed"][0])
        x0 = self.initial_state(P, vref)[0]
        tp, flags = self._tp, self._flags
        aux = np.empty(N_AUX)

        def f(t: float, x: np.ndarray) -> np.ndarray:
            dx = np.empty(N_STATE)
            rhs_nb(np.ascontiguousarray(x, dtype=float), float(manoeuvre.steer(np.array([t]))[0]),
                   vref, row, tp, flags, dx, aux)
            return dx

        return f, x0
