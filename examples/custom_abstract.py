"""A user-supplied abstract model for a study's ``[abstract] model = "custom_abstract.py:Class"``.

Any class satisfies :class:`bayesval.vehicles.protocol.AbstractModel` that has

- ``uncertain: frozenset[str]``: the per-sample parameters its ``simulate`` accepts (may be empty), and
- ``simulate(samples, manoeuvre, dt, inputs) -> xarray.Dataset``: ``samples`` maps each of those names
  to an (n,) array, ``manoeuvre.steer(t)`` is the road-wheel steer angle [rad] on
  ``manoeuvre.time_grid(dt)``, ``inputs`` (:class:`bayesval.vehicles.inputs.DriveInputs`) carries the
  reference run's speed ``vx`` (n, time) [m/s], axle loads ``fz`` (n, 5, time) [N] and added masses
  ``m_add`` (n, 2) [kg]; it returns a (sample, time) Dataset with the variables of
  :data:`bayesval.vehicles.outputs.VARIABLES` the study's metrics read and the ``failed`` /
  ``failure_reason`` flags (build it with :func:`bayesval.vehicles.outputs.make_dataset`).

The campaign builds one instance per test case, ``Class(**arguments)``: the keyword arguments of
``[abstract.params]`` with the test case's ``overrides`` and ``factors`` in their place.

This example is the built-in single-track model (thesis §3.2) with a gain on the front-axle cornering
coefficient: ``front_gain = 1`` is the built-in model with the same parameters, so a study with it
gives the d of the built-in model exactly. The other keyword arguments are
:class:`bayesval.vehicles.params.AbstractParams` fields (Table 5.1 defaults).
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from bayesval.errors import ParameterError
from bayesval.manoeuvres import Manoeuvre
from bayesval.vehicles.inputs import DriveInputs
from bayesval.vehicles.params import AbstractParams
from bayesval.vehicles.single_track import simulate_abstract


class SingleTrackWithGain:
    """The single-track model with the front-axle cornering coefficient Ccy11 × ``front_gain``."""

    uncertain: frozenset[str] = frozenset()

    def __init__(self, front_gain: float = 1.0, **params: float) -> None:
        if not isinstance(front_gain, int | float) or not math.isfinite(front_gain) or front_gain <= 0:
            raise ParameterError("front_gain", front_gain, "must be a finite number > 0", "abstract.params")
        self.front_gain = float(front_gain)
        self.params = AbstractParams().with_overrides(source="abstract.params", **params)

    def simulate(self, samples: dict[str, np.ndarray], manoeuvre: Manoeuvre, dt: float,
                 inputs: DriveInputs) -> xr.Dataset:
        params = self.params.with_overrides(Ccy11=self.params.Ccy11 * self.front_gain)
        run = simulate_abstract(params, manoeuvre, dt=dt, inputs=inputs)
        run.attrs["model"] = f"single-track model, front gain {self.front_gain:g}"
        return run
