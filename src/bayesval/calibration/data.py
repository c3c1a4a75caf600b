"""The calibration data: the study's reference model run once on every calibration manoeuvre at the
design points, and the time series the abstract model is compared with.

As in the campaign (thesis §4.2, §5.2.1) the reference's speed, axle loads and added masses drive the
abstract model (:class:`bayesval.vehicles.inputs.DriveInputs`). The compared points of a channel are
the reference's series every ``interval`` seconds from the moment the steering starts (before it
both models drive straight and agree trivially).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bayesval.calibration.design import Design
from bayesval.campaign.config import Study
from bayesval.campaign.plugins import reference_for
from bayesval.campaign.runner import split_uncertain
from bayesval.errors import BayesvalError, ParameterError
from bayesval.manoeuvres import Manoeuvre
from bayesval.vehicles.inputs import DriveInputs
from bayesval.vehicles.params import AXLE_IDS, LOAD_SENSITIVITY
from bayesval.vehicles.single_track import StagedInputs, stage_inputs, static_axle_loads


@dataclass(frozen=True)
class Experiment:
    """One calibration manoeuvre at all P design points.

    ``inputs``: the reference's inputs for the abstract model (P samples); ``abstract_samples``: values
    of uncertain parameters that belong to the abstract model (P,); ``index`` (K,) the compared grid
    points; ``observed`` (C, P, K) the reference's channels there; ``reference`` (C, P, N + 1) its full
    series (for the fit plots); ``load_ratio`` (P, 5) static axle loads over the zero-payload loads."""

    label: str
    manoeuvre: Manoeuvre
    t: np.ndarray
    inputs: StagedInputs
    abstract_samples: dict[str, np.ndarray]
    index: np.ndarray
    observed: np.ndarray
    reference: np.ndarray
    load_ratio: np.ndarray


@dataclass(frozen=True)
class CalibrationData:
    """All experiments; ``observed`` (C, N) concatenates them per channel (N points per channel)."""

    experiments: tuple[Experiment, ...]
    channels: tuple[str, ...]
    points: dict[str, np.ndarray]
    seconds: float

    @property
    def observed(self) -> np.ndarray:
        return np.concatenate([e.observed.reshape(len(self.channels), -1) for e in self.experiments], axis=1)

    @property
    def n_per_channel(self) -> int:
        return sum(e.observed.shape[1] * e.observed.shape[2] for e in self.experiments)

    def k_bounds(self) -> dict[str, tuple[float, float]]:
        """Per load sensitivity k_i, the open interval in which every coefficient
        Ccy_i · (1 + k_i (r − 1)) of the data's load ratios r stays > 0."""
        r = np.concatenate([e.load_ratio for e in self.experiments], axis=0)
        out = {}
        for j, name in enumerate(LOAD_SENSITIVITY):
            above, below = r[:, j][r[:, j] > 1], r[:, j][r[:, j] < 1]
            lo = float(np.max(-1.0 / (above - 1.0))) if above.size else -np.inf
            hi = float(np.min(1.0 / (1.0 - below))) if below.size else np.inf
            out[name] = (lo, hi)
        return out

    def to_dict(self) -> dict:
        return {
            "manoeuvres": [{"label": e.label, "manoeuvre": _describe(e.manoeuvre),
                            "points_compared": int(e.index.size), "load_ratio": e.load_ratio}
                           for e in self.experiments],
            "points": self.points,
            "channels": list(self.channels),
            "points_per_channel": self.n_per_channel,
            "axles": [f"{a}" for a in AXLE_IDS],
        }


def _describe(man: Manoeuvre) -> dict:
    from dataclasses import asdict

    return {k: v for k, v in asdict(man).items()}


def _run_one(study: Study, ref, k: int, label: str, man: Manoeuvre, samples: dict[str, np.ndarray],
             n: int):
    """The reference on ``man`` at all points; a manoeuvre it cannot run is an error naming it."""
    where = ("calibration", "manoeuvres", k)
    try:
        run = ref.simulate(samples, man, study.spec.dt)
    except BayesvalError as exc:
        raise study.error(where, label, f"the reference model cannot run it: {exc}") from None
    if run.sizes.get("sample") != n:
        raise study.error(where, label,
                          f"the reference model returned {run.sizes.get('sample')} runs for {n}")
    failed = np.flatnonzero(np.asarray(run["failed"].values, bool))
    if failed.size:
        i = int(failed[0])
        at = ", ".join(f"{name} = {v[i]:.4g}" for name, v in samples.items())
        raise study.error(where, label, f"the reference model cannot run it at {at}: "
                                        f"{run['failure_reason'].values[i]}")
    return run


def run_reference(study: Study, design: Design) -> CalibrationData:
    """Run the study's reference on every calibration manoeuvre at the design points (once)."""
    import time

    t0 = time.perf_counter()
    ref = reference_for(study)
    to_ref, to_abs = split_uncertain(study, frozenset(ref.uncertain))
    n = design.n_points
    ref_samples = {k: np.asarray(design.points[k], float) for k in to_ref}
    abs_samples = {k: np.asarray(design.points[k], float) for k in to_abs}
    base = study.abstract_params()
    fz0 = static_axle_loads(base)
    dt = study.spec.dt
    experiments = []
    for k, cm in enumerate(design.manoeuvres):
        run = _run_one(study, ref, k, cm.label, cm.manoeuvre, ref_samples, n)
        missing = [c for c in design.channels if c not in run]
        if missing:
            raise study.error(("calibration", "channels"), missing[0],
                              f"the reference model does not output it (manoeuvre {cm.label})")
        for v in ("m_add1", "m_add2", "vx1"):
            if v not in run:
                raise study.error(("reference", "model"), study.spec.reference.model,
                                  f"its runs lack {v!r}, needed to drive the abstract model")
        t = run["time"].values
        # a closed-loop manoeuvre's steer is what the reference's driver applied, per sample
        steer = run["steer"].values if cm.manoeuvre.closed_loop else cm.manoeuvre.steer(t)
        moving = np.flatnonzero(np.any(np.abs(np.atleast_2d(steer)) > 0, axis=0))
        if moving.size == 0:
            raise study.error(("calibration", "manoeuvres", k), cm.label, "never steers: nothing to compare")
        step = max(1, int(round(design.interval / dt)))
        index = np.arange(moving[0], t.size, step)
        series = np.stack([np.asarray(run[c].values, float) for c in design.channels])  # (C, P, N + 1)
        if not np.isfinite(series[:, :, index]).all():
            raise study.error(("calibration", "manoeuvres", k), cm.label,
                              "the reference's compared series are not finite")
        inputs = DriveInputs.from_run(run, closed_loop=cm.manoeuvre.closed_loop)
        try:
            staged = stage_inputs(inputs, cm.manoeuvre, dt)
        except ParameterError as exc:
            raise study.error(("calibration", "manoeuvres", k), cm.label,
                              f"the reference's inputs cannot drive the abstract model: {exc}") from None
        experiments.append(Experiment(
            label=cm.label, manoeuvre=cm.manoeuvre, t=t, inputs=staged, abstract_samples=abs_samples,
            index=index, observed=series[:, :, index], reference=series,
            load_ratio=inputs.fz[:, :, 0] / fz0))
    return CalibrationData(tuple(experiments), design.channels, dict(design.points), time.perf_counter() - t0)
