"""A user-supplied reference model for ``bayesval campaign``, loaded from ``module:Class``.

Any class with an ``uncertain`` attribute (the per-sample parameter names it accepts) and a
``simulate(samples, manoeuvre, dt) -> xarray.Dataset`` method satisfies
:class:`bayesval.vehicles.protocol.ReferenceModel`. The returned Dataset has dims (sample, time), the
variables of :data:`bayesval.vehicles.outputs.VARIABLES` (speed ``vx1``, axle loads ``fz_<axle>``,
yaw rates, accelerations, axle positions ...), the added masses ``m_add1``, ``m_add2`` (sample) [kg]
and the ``failed``/``failure_reason`` flags; the campaign feeds its speed, axle loads and added
masses to the abstract model (thesis §4.2).

This example plays the reference with the single-track model itself, under "true" parameters
that may differ from the abstract model's (keyword arguments, e.g. ``Ccy12 = 6.5``), and a payload
of ``payload_fraction · payload_mass`` kg placed on the semitrailer at its CoG. Static axle loads
follow from equilibrium with the tridem sharing its load equally, and the added mass of each unit is
m_add,i = (ΣF_zi(p) − ΣF_zi(0))/g (§4.2): part of the payload rests on the tractor through the king pin.

Use it from a study file::

    [reference]
    model = "custom_reference.py:SingleTrackReference"   # path relative to the study file
    [reference.params]
    Ccy12 = 6.5
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from bayesval.errors import ParameterError
from bayesval.manoeuvres import Manoeuvre
from bayesval.vehicles.inputs import DriveInputs
from bayesval.vehicles.params import AbstractParams, G
from bayesval.vehicles.single_track import simulate_abstract, static_axle_loads


class SingleTrackReference:
    """The single-track model with its own parameters and a payload on the semitrailer."""

    uncertain = frozenset({"payload_fraction"})

    def __init__(self, payload_mass: float = 24000.0, **true_params: float) -> None:
        if not np.isfinite(payload_mass) or payload_mass < 0:
            raise ParameterError(
                "payload_mass", payload_mass, "must be a finite mass >= 0 [kg]", "reference.params"
            )
        self.payload_mass = float(payload_mass)
        self.params = AbstractParams().with_overrides(source="reference.params", **true_params)

    def added_masses(self, p: np.ndarray) -> np.ndarray:
        """(n, 2) added masses [kg] of tractor and semitrailer for payload fractions ``p``."""
        payload = np.zeros((p.size, 2))
        payload[:, 1] = p * self.payload_mass
        new = static_axle_loads(self.params, m_add=payload)
        old = static_axle_loads(self.params)
        d1 = (new[:, :2].sum(axis=1) - old[0, :2].sum()) / G
        d2 = (new[:, 2:].sum(axis=1) - old[0, 2:].sum()) / G
        return np.stack([d1, d2], axis=1)

    def simulate(self, samples: dict[str, np.ndarray], manoeuvre: Manoeuvre, dt: float = 0.01) -> xr.Dataset:
        unknown = set(samples) - self.uncertain
        if unknown:
            raise ParameterError(
                sorted(unknown)[0],
                "per-sample values",
                f"unknown; accepted: {sorted(self.uncertain)}",
                "samples",
            )
        p = np.asarray(samples["payload_fraction"], dtype=float).reshape(-1)
        bad = np.flatnonzero(~np.isfinite(p) | (p < 0) | (p > 1))
        if bad.size:
            raise ParameterError(
                f"payload_fraction[{bad[0]}]", float(p[bad[0]]), "must lie in [0, 1]", "samples"
            )
        t = manoeuvre.time_grid(dt)
        payload = np.zeros((p.size, 2))
        payload[:, 1] = p * self.payload_mass
        loads = static_axle_loads(self.params, m_add=payload)  # (n, 5) [N], payload at the trailer CoG
        inputs = DriveInputs(
            t=t,
            vx=np.full((p.size, t.size), float(manoeuvre.speed)),
            fz=np.repeat(loads[:, :, None], t.size, axis=2),
            m_add=self.added_masses(p),
        )
        run = simulate_abstract(self.params, manoeuvre, dt=dt, inputs=inputs)
        run.attrs["model"] = "example single-track reference"
        return run
