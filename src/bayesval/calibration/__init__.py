"""Bayesian calibration of the abstract model against its reference (thesis §6.3, future work: "Bayesian
calibration"); ``docs/calibration.md``.

    result = calibrate(study)                 # reference runs, mode fit, emcee draws, summaries
    result.to_dict()                          # calibration.json
    result.calibrated_study()                 # the study with the posterior means in [vehicle]
    write_calibration(result, out_dir)        # calibration.json, calibrated.toml, plots, HTML

The reference runs on calibration manoeuvres that are not the validation manoeuvre (a step steer and
a slow ramp at the study speed by default), at points spread over the uncertain parameters' range;
the abstract model, driven by the reference's speed, axle loads and added masses as in the campaign,
is compared on yaw rates, lateral accelerations and articulation angle, with one error scale per
channel estimated too.
"""

from __future__ import annotations

import time
from pathlib import Path

from bayesval.calibration.data import CalibrationData, run_reference
from bayesval.calibration.design import DEFAULT_PARAMS, Design, make_design
from bayesval.calibration.forward import ForwardModel
from bayesval.calibration.posterior import LeastSquaresFit, Posterior, fit_mode, least_squares_fit
from bayesval.calibration.result import CalibrationError, CalibrationResult
from bayesval.calibration.sampler import sample_posterior
from bayesval.calibration.summary import summarise
from bayesval.campaign.config import Study, load_study
from bayesval.progress import NullProgress, Progress

#: walkers when ``[calibration] walkers = 0``: independent chains, enough for R-hat across them
DEFAULT_WALKERS = 16

__all__ = [
    "DEFAULT_PARAMS",
    "CalibrationError",
    "CalibrationResult",
    "Design",
    "ForwardModel",
    "calibrate",
    "least_squares_calibration",
    "make_design",
    "write_calibration",
]


def _study(study: Study | str | Path | None) -> Study:
    return study if isinstance(study, Study) else load_study(study)


def _problem(study: Study, design: Design, progress: Progress) -> tuple[CalibrationData, Posterior]:
    progress.start("calibration reference", None)
    data = run_reference(study, design)
    progress.finish("calibration reference", data.seconds)
    forward = ForwardModel(data, design.parameters, study.abstract_params(), study.spec.dt)
    return data, Posterior(forward, data, design.parameters)


def calibrate(study: Study | str | Path | None = None, *, params: list[str] | None = None,
              manoeuvres: list[str] | None = None, draws: int | None = None, seed: int | None = None,
              progress: Progress | None = None) -> CalibrationResult:
    """Calibrate ``study``'s abstract model against its reference (``[calibration]``; the arguments
    replace its ``params`` — entries ``NAME`` or tied ``NAME=NAME...`` —, ``manoeuvres`` (labels),
    ``draws`` and the seed). Bad input raises :class:`bayesval.errors.ParameterError` naming the field;
    a sampler that does not converge gives ``result.converged = False`` and a warning, never an
    exception (``result.calibrated_study()`` then refuses)."""
    progress = progress or NullProgress()
    t0 = time.perf_counter()
    study = _study(study)
    design = make_design(study, params=params, manoeuvres=manoeuvres, draws=draws, seed=seed)
    data, post = _problem(study, design, progress)
    t1 = time.perf_counter()
    progress.start("calibration fit", None)
    mode = fit_mode(post)
    progress.finish("calibration fit", mode.seconds)
    t2 = time.perf_counter()
    chains = sample_posterior(post, mode, walkers=design.walkers or DEFAULT_WALKERS, draws=design.draws,
                              burn=design.burn, seed=design.seed, progress=progress)
    t3 = time.perf_counter()
    timings = {"reference": t1 - t0, "mode_fit": t2 - t1, "sampling": t3 - t2}
    result = summarise(study, design, data, post, mode, chains, timings)
    timings["summary"] = time.perf_counter() - t3
    timings["total"] = time.perf_counter() - t0
    return result


def least_squares_calibration(study: Study | str | Path | None = None, *, params: list[str] | None = None,
                              manoeuvres: list[str] | None = None) -> LeastSquaresFit:
    """A plain least-squares fit of the same parameters on the same reference runs (the benchmark's
    yardstick; no priors, no error model, no intervals)."""
    study = _study(study)
    design = make_design(study, params=params, manoeuvres=manoeuvres)
    _, post = _problem(study, design, NullProgress())
    return least_squares_fit(post)


def write_calibration(result: CalibrationResult, out_dir: str | Path) -> dict[str, Path]:
    """Write ``calibration.json``, ``calibrated.toml`` (only if converged), the plots and
    ``calibration.html`` to ``out_dir``; returns the paths written by name."""
    from bayesval.calibration.output import write_all

    return write_all(result, Path(out_dir))

