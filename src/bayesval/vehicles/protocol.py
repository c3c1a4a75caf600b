"""The protocols a reference ("implementation") model and an abstract model fulfil; the campaign talks
only to these."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
import xarray as xr

from bayesval.manoeuvres import Manoeuvre
from bayesval.vehicles.inputs import DriveInputs


@runtime_checkable
class ReferenceModel(Protocol):
    """A reference model simulates a batch of samples of its uncertain parameters.

    ``simulate`` returns a (sample, time) Dataset with every variable of
    :data:`bayesval.vehicles.outputs.VARIABLES`, plus ``m_add1``, ``m_add2`` (sample) [kg] and the
    ``failed``/``failure_reason`` flags, so that :meth:`DriveInputs.from_run` can feed the abstract model.
    It may add per-sample ``validity`` (int bit flags of :mod:`bayesval.vehicles.reference.validity`,
    0 inside its validity envelope), ``validity_time`` [s] and ``validity_reason``; a campaign then
    flags those samples' d. Without them every sample counts as inside.
    """

    #: names of the per-sample parameters ``simulate`` accepts, e.g. ``{"payload_fraction"}``.
    uncertain: frozenset[str]

    def simulate(self, samples: dict[str, np.ndarray], manoeuvre: Manoeuvre, dt: float) -> xr.Dataset:
        ...


@runtime_checkable
class GivenRuns(Protocol):
    """A reference whose runs are given rather than simulated (recorded runs): the campaign's
    sample k is its run k, with the uncertain parameters' values it was recorded at.

    ``load`` returns the runs as ``simulate`` does (the same Dataset schema); ``nearest_run`` picks
    the run that stands for the nominal parameter values.
    """

    uncertain: frozenset[str]
    n_runs: int

    def run_values(self, runs: np.ndarray) -> dict[str, np.ndarray]:
        ...

    def nearest_run(self, values: dict[str, float]) -> int:
        ...

    def load(self, runs: np.ndarray, manoeuvre: Manoeuvre, dt: float) -> xr.Dataset:
        ...


@runtime_checkable
class AbstractModel(Protocol):
    """An abstract model, driven by a reference run (thesis §4.2): the built-in single-track model
    or a user class of ``[abstract] model``, one instance per test case.

    ``simulate`` takes the per-sample values of the uncertain parameters it knows (names in
    ``uncertain``, each an (n,) array; empty when none), the manoeuvre (steer δ(t) [rad]), the step
    ``dt`` [s] and the reference's :class:`~bayesval.vehicles.inputs.DriveInputs` (n samples: speed
    profile [m/s], axle loads [N], added masses [kg] on the manoeuvre's time grid). It returns a
    (sample, time) Dataset of those n samples with the variables the study's metrics read (those of
    :data:`bayesval.vehicles.outputs.VARIABLES`) and the ``failed``/``failure_reason`` flags.
    """

    #: names of the per-sample parameters ``simulate`` accepts (may be empty).
    uncertain: frozenset[str]

    def simulate(self, samples: dict[str, np.ndarray], manoeuvre: Manoeuvre, dt: float,
                 inputs: DriveInputs) -> xr.Dataset:
        ...
