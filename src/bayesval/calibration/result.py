"""The result of a calibration: posterior summaries per parameter and per error scale, correlations,
identifiability, convergence, the fit against the reference, and the calibrated study."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bayesval.calibration.data import CalibrationData
from bayesval.calibration.design import Design
from bayesval.calibration.posterior import LaplaceFit
from bayesval.calibration.sampler import Chains
from bayesval.campaign.config import Study
from bayesval.errors import BayesvalError
from bayesval.vehicles.outputs import VARIABLES
from bayesval.vehicles.params import UNITS, AbstractParams

HDI_PROB = 0.95


class CalibrationError(BayesvalError):
    """A calibration result cannot be used as asked (e.g. a calibrated study from a sampler that did not
    converge)."""


@dataclass(frozen=True)
class ParameterSummary:
    """Posterior of one estimated quantity (``members``: the model parameters it sets)."""

    label: str
    members: tuple[str, ...]
    units: str
    mean: float
    sd: float
    hdi: tuple[float, float]
    median: float
    mode: float
    start: float
    prior: str
    prior_mean: float
    prior_sd: float
    contraction: float
    sd_rel: float
    sqrt_vif: float
    at_bound: bool
    rhat: float
    ess_bulk: float
    ess_tail: float
    identifiable: bool
    reasons: tuple[str, ...]

    def to_dict(self) -> dict:
        return {"mean": self.mean, "sd": self.sd, "hdi": list(self.hdi), "identifiable": self.identifiable,
                "units": self.units, "median": self.median, "mode": self.mode, "start": self.start,
                "estimated_as": self.label, "tied": list(self.members) if len(self.members) > 1 else [],
                "prior": {"distribution": self.prior, "mean": self.prior_mean, "sd": self.prior_sd},
                "contraction": self.contraction, "sd_rel": self.sd_rel, "sqrt_vif": self.sqrt_vif,
                "at_bound": self.at_bound, "rhat": self.rhat, "ess_bulk": self.ess_bulk,
                "ess_tail": self.ess_tail, "not_identifiable_because": list(self.reasons)}


@dataclass(frozen=True)
class NoiseSummary:
    """Posterior of one channel's error scale σ_c, and how well the fit matches there."""

    channel: str
    units: str
    mean: float
    sd: float
    hdi: tuple[float, float]
    rhat: float
    rms_rel_calibrated: float
    rms_rel_start: float
    lag1_autocorrelation: float

    def to_dict(self) -> dict:
        return {"mean": self.mean, "sd": self.sd, "hdi": list(self.hdi), "units": self.units,
                "rhat": self.rhat, "rms_residual_relative": {"calibrated": self.rms_rel_calibrated,
                                                             "start": self.rms_rel_start},
                "residual_lag1_autocorrelation": self.lag1_autocorrelation}


@dataclass(frozen=True)
class FitSeries:
    """Full time series of one calibration manoeuvre, (C, P, N + 1): the reference, the abstract model
    at the posterior means and at the study's ``[vehicle]`` values (before calibration)."""

    label: str
    t: np.ndarray
    reference: np.ndarray
    calibrated: np.ndarray
    start: np.ndarray


@dataclass
class CalibrationResult:
    """What :func:`bayesval.calibration.calibrate` returns; ``to_dict()`` is ``calibration.json``."""

    study: Study
    design: Design
    data: CalibrationData
    parameters: dict[str, ParameterSummary]
    noise: dict[str, NoiseSummary]
    correlation: np.ndarray
    collinear: list[tuple[tuple[str, ...], float]]
    chains: Chains
    mode: LaplaceFit
    fit_series: list[FitSeries]
    converged: bool
    timings: dict[str, float]
    warnings: list[str] = field(default_factory=list)

    @property
    def seconds(self) -> float:
        return self.timings.get("total", float("nan"))

    @property
    def not_identifiable(self) -> list[str]:
        return [label for label, s in self.parameters.items() if not s.identifiable]

    def values(self) -> dict[str, float]:
        """Posterior means by abstract-model parameter name (every member of a tied group)."""
        return {m: s.mean for s in self.parameters.values() for m in s.members}

    def calibrated_params(self) -> AbstractParams:
        """The study's ``[vehicle]`` parameters with the posterior means."""
        return self.study.abstract_params().with_overrides(source="calibration", **self.values())

    def calibrated_study(self, *, allow_unconverged: bool = False) -> Study:
        """The study with the posterior means in ``[vehicle]`` (test cases kept: ``factors`` then scale
        the calibrated values). Raises :class:`CalibrationError` if the sampler did not converge,
        unless ``allow_unconverged``."""
        if not self.converged and not allow_unconverged:
            raise CalibrationError("the calibration did not converge (" + "; ".join(self.rhat_failures())
                                   + "): its posterior means are not a calibrated model")
        spec = self.study.spec
        vehicle = {**spec.vehicle, **self.values()}
        return Study(spec.model_copy(update={"vehicle": vehicle}), source=f"{self.study.source} (calibrated)",
                     base_dir=self.study.base_dir)

    def rhat_failures(self) -> list[str]:
        limit = self.design.max_rhat
        out = [f"{s.label}: R-hat = {s.rhat:.4f} > {limit:g}" for s in self.parameters.values()
               if not s.rhat <= limit]
        out += [f"sigma_{n.channel}: R-hat = {n.rhat:.4f} > {limit:g}" for n in self.noise.values()
                if not n.rhat <= limit]
        return out

    def to_dict(self) -> dict:
        labels = list(self.design.labels)
        per_member = {m: s.to_dict() for s in self.parameters.values() for m in s.members}
        c = self.chains
        return {
            "study": self.study.name,
            "parameters": per_member,
            "noise": {k: v.to_dict() for k, v in self.noise.items()},
            "correlation": {"parameters": labels, "matrix": self.correlation},
            "collinear_groups": [{"parameters": list(g), "collinearity_index": gamma}
                                 for g, gamma in self.collinear],
            "not_identifiable": self.not_identifiable,
            "converged": self.converged,
            "warnings": list(self.warnings),
            "diagnostics": {
                "sampler": "emcee, independence Metropolis-Hastings walkers (Student t proposal from the "
                           "Laplace fit, re-fitted after burn-in)",
                "walkers": int(c.u.shape[1]), "steps": int(c.u.shape[0]), "burn_in_steps": self.design.burn,
                "draws": c.n_draws, "acceptance_mean": float(np.mean(c.acceptance)),
                "acceptance_min": float(np.min(c.acceptance)),
                "rhat_max": max([s.rhat for s in self.parameters.values()]
                                + [n.rhat for n in self.noise.values()]),
                "rhat_limit": self.design.max_rhat,
                "ess_bulk_min": min(s.ess_bulk for s in self.parameters.values()),
                "rhat_failures": self.rhat_failures(),
                "mode_fit": {"evaluations": self.mode.evaluations, "least_squares_nfev": self.mode.iterations,
                             "log_posterior": self.mode.log_prob},
                "model_runs_per_parameter_set": self.design.n_points * len(self.data.experiments),
                "parameter_sets_evaluated": self.mode.evaluations + c.evaluations,
            },
            "data": {**self.data.to_dict(), "levels": list(self.design.levels),
                     "interval_s": self.design.interval, "dt_s": self.study.spec.dt},
            "seconds": self.seconds,
            "timings": dict(self.timings),
        }


def units_of(members: tuple[str, ...]) -> str:
    return UNITS.get(members[0], "")


def channel_units(channel: str) -> str:
    return VARIABLES.get(channel, ("", ""))[0]
