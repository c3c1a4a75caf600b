"""The abstract model as a function of the estimated parameters, vectorised over parameter sets: one
batched compiled run per calibration manoeuvre for m parameter sets × P design points."""

from __future__ import annotations

import numpy as np

from bayesval.calibration.data import CalibrationData
from bayesval.calibration.design import Parameter
from bayesval.vehicles.params import AbstractParams
from bayesval.vehicles.single_track import OUTPUTS, StagedInputs, integrate_abstract


class ForwardModel:
    """``model(theta)`` with ``theta`` (m, n_params) in :class:`Parameter` order returns the abstract
    model's compared channels (C, m, N), in the order of ``data.observed``; NaN where a run failed.

    ``base``: the abstract-model parameters that are not estimated (the study's ``[vehicle]``)."""

    def __init__(self, data: CalibrationData, parameters: tuple[Parameter, ...], base: AbstractParams,
                 dt: float) -> None:
        self.data = data
        self.parameters = parameters
        self.base = base
        self.dt = dt
        self._channels = [OUTPUTS.index(c) for c in data.channels]
        self._repeated: dict[tuple[int, int], StagedInputs] = {}  # (experiment, m) -> tiled inputs
        self.evaluations = 0  # parameter sets simulated, for the cost report

    def per_sample(self, theta: np.ndarray, n_points: int) -> dict[str, np.ndarray]:
        """Per-sample parameter values for m parameter sets × ``n_points`` (sample w · P + j)."""
        out = {}
        for j, p in enumerate(self.parameters):
            for member in p.members:
                out[member] = np.repeat(theta[:, j], n_points)
        return out

    def _inputs(self, k: int, m: int) -> StagedInputs:
        key = (k, m)
        if key not in self._repeated:
            if len(self._repeated) > 16:
                self._repeated.clear()
            self._repeated[key] = self.data.experiments[k].inputs.repeat(m)
        return self._repeated[key]

    def series(self, theta: np.ndarray, k: int, *, full: bool = False) -> np.ndarray:
        """Channels of experiment ``k`` for every parameter set: (C, m, P, K), or (C, m, P, N + 1)
        with ``full``."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        m = theta.shape[0]
        exp = self.data.experiments[k]
        n_points = exp.load_ratio.shape[0]
        per_sample = self.per_sample(theta, n_points)
        per_sample.update({name: np.tile(v, m) for name, v in exp.abstract_samples.items()})
        run = integrate_abstract(self.base, exp.manoeuvre, dt=self.dt, inputs=self._inputs(k, m),
                                 per_sample=per_sample)
        out = run.series[self._channels]
        if not full:
            out = out[:, :, exp.index]
        return out.reshape(len(self._channels), m, n_points, -1)

    def __call__(self, theta: np.ndarray) -> np.ndarray:
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        self.evaluations += theta.shape[0]
        parts = [self.series(theta, k).reshape(len(self._channels), theta.shape[0], -1)
                 for k in range(len(self.data.experiments))]
        return np.concatenate(parts, axis=2)
