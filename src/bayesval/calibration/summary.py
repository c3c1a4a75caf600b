"""From the posterior draws to a :class:`CalibrationResult`: summaries, convergence, identifiability,
the fit's time series and the warnings a user must read."""

from __future__ import annotations

import numpy as np

from bayesval.calibration import identifiability as ident
from bayesval.calibration.data import CalibrationData
from bayesval.calibration.design import Design
from bayesval.calibration.posterior import NOISE_FLOOR, LaplaceFit, Posterior, jacobian
from bayesval.calibration.result import (
    HDI_PROB,
    CalibrationResult,
    FitSeries,
    NoiseSummary,
    ParameterSummary,
    channel_units,
    units_of,
)
from bayesval.calibration.sampler import Chains, convergence
from bayesval.campaign.config import Study
from bayesval.vehicles.params import LOAD_SENSITIVITY

#: lag-1 autocorrelation of the residuals above which the intervals are said to be too narrow
MAX_LAG1 = 0.8


def _hdi(x: np.ndarray) -> tuple[float, float]:
    import arviz as az

    lo, hi = az.hdi(np.asarray(x, dtype=float), hdi_prob=HDI_PROB)
    return float(lo), float(hi)


def _effect_scale(data: CalibrationData, members: tuple[str, ...], positive: bool, mean: float) -> float:
    """What an sd is relative to: |mean| for a positive parameter; for a load sensitivity k the reciprocal
    of the data's largest |r − 1| of its axles (the sd of the coefficient factor 1 + k (r − 1))."""
    if positive:
        return abs(mean)
    r = np.concatenate([e.load_ratio for e in data.experiments], axis=0)
    spread = max(float(np.max(np.abs(r[:, LOAD_SENSITIVITY.index(m)] - 1.0))) for m in members)
    return 1.0 / spread if spread > 0 else np.inf


def _lag1(residual: np.ndarray, data: CalibrationData) -> np.ndarray:
    """Lag-1 autocorrelation per channel of ``residual`` (C, N), within each compared series."""
    out = np.zeros(residual.shape[0])
    for c in range(residual.shape[0]):
        num = den = 0.0
        off = 0
        for e in data.experiments:
            P, K = e.observed.shape[1:]
            x = residual[c, off:off + P * K].reshape(P, K)
            off += P * K
            x = x - x.mean(axis=1, keepdims=True)
            num += float(np.sum(x[:, 1:] * x[:, :-1]))
            den += float(np.sum(x * x))
        out[c] = num / den if den > 0 else 0.0
    return out


def summarise(study: Study, design: Design, data: CalibrationData, post: Posterior, mode: LaplaceFit,
              chains: Chains, timings: dict[str, float]) -> CalibrationResult:
    """Summaries of the draws; one more batched run of the abstract model at the posterior means (for
    the sensitivities and the fit plots)."""
    rng = np.random.default_rng(design.seed + 3)
    labels = design.labels
    theta = chains.theta.reshape(-1, len(labels))
    conv = convergence(chains.theta)
    sigma = post.noise_draws(chains.sse, rng)  # (steps, walkers, C)
    conv_sigma = convergence(sigma)
    mean = theta.mean(axis=0)
    u_mean = post.u(mean)
    f_mean, J = jacobian(post, u_mean)
    sse_mean = np.einsum("cn,cn->c", f_mean - post.y, f_mean - post.y)
    R = ident.information_correlation(J, post.a / (post.b + 0.5 * sse_mean))
    vif = ident.sqrt_vif(R)
    groups = ident.collinear_groups(R, labels)

    parameters = {}
    for j, p in enumerate(design.parameters):
        x = theta[:, j]
        m, sd = float(x.mean()), float(x.std(ddof=1))
        hdi = _hdi(x)
        prior_var = float(p.prior.var())
        contraction = 1.0 - sd**2 / prior_var if np.isfinite(prior_var) and prior_var > 0 else np.nan
        sd_rel = sd / _effect_scale(data, p.members, p.positive, m)
        lo, hi = post.lower[j], post.upper[j]
        at_bound = bool((hdi[0] - lo) < 0.05 * sd or (hi - hdi[1]) < 0.05 * sd)
        reasons = ident.judge(sd_rel=sd_rel, contraction=contraction, vif=float(vif[j]), at_bound=at_bound)
        parameters[p.label] = ParameterSummary(
            label=p.label, members=p.members, units=units_of(p.members), mean=m, sd=sd, hdi=hdi,
            median=float(np.median(x)), mode=float(mode.theta[j]), start=p.start, prior=p.prior_text,
            prior_mean=float(p.prior.mean()), prior_sd=float(p.prior.std()), contraction=contraction,
            sd_rel=float(sd_rel), sqrt_vif=float(vif[j]), at_bound=at_bound, rhat=float(conv["rhat"][j]),
            ess_bulk=float(conv["ess_bulk"][j]), ess_tail=float(conv["ess_tail"][j]),
            identifiable=not reasons, reasons=tuple(reasons))

    start = np.array([p.start for p in design.parameters])
    f_start = post.forward(start[None])[:, 0, :]
    rms_mean = np.sqrt(sse_mean / post.y.shape[1]) / post.rms
    rms_start = np.sqrt(np.nansum((f_start - post.y) ** 2, axis=1) / post.y.shape[1]) / post.rms
    lag1 = _lag1(f_mean - post.y, data)
    noise = {}
    s_flat = sigma.reshape(-1, sigma.shape[-1])
    for c, channel in enumerate(data.channels):
        x = s_flat[:, c]
        noise[channel] = NoiseSummary(
            channel=channel, units=channel_units(channel), mean=float(x.mean()), sd=float(x.std(ddof=1)),
            hdi=_hdi(x), rhat=float(conv_sigma["rhat"][c]), rms_rel_calibrated=float(rms_mean[c]),
            rms_rel_start=float(rms_start[c]), lag1_autocorrelation=float(lag1[c]))

    fits = []
    both = np.vstack([mean, start])
    for k, e in enumerate(data.experiments):
        s = post.forward.series(both, k, full=True)  # (C, 2, P, N + 1)
        fits.append(FitSeries(label=e.label, t=e.t, reference=e.reference, calibrated=s[:, 0], start=s[:, 1]))

    corr = np.corrcoef(theta.T) if len(labels) > 1 else np.ones((1, 1))
    result = CalibrationResult(study=study, design=design, data=data, parameters=parameters, noise=noise,
                               correlation=np.atleast_2d(corr), collinear=groups, chains=chains, mode=mode,
                               fit_series=fits, converged=False, timings=timings)
    failures = result.rhat_failures()
    result.converged = not failures
    result.warnings.extend(_warnings(result, failures, lag1))
    return result


def _warnings(result: CalibrationResult, failures: list[str], lag1: np.ndarray) -> list[str]:
    out = []
    if failures:
        out.append("the sampler did not converge (" + "; ".join(failures) + "): no calibrated study is "
                   "written; see the collinear groups and non-identifiable parameters")
    for s in result.parameters.values():
        if not s.identifiable:
            out.append(f"{s.label} is not identifiable from the calibration manoeuvres: "
                       + "; ".join(s.reasons))
    kinds = {p.label: p.positive for p in result.design.parameters}
    for group, gamma in result.collinear:
        tie = (f"tie them (e.g. {'='.join(group)}) or " if len({kinds[g] for g in group}) == 1
               and all("=" not in g for g in group) else "")
        out.append(f"{', '.join(group)} are collinear (collinearity index {gamma:.3g}): the manoeuvres "
                   f"determine only combinations of them; {tie}calibrate on manoeuvres that separate them")
    for c, channel in enumerate(result.data.channels):
        # residuals at the noise floor (an exact reproduction) have no meaningful correlation
        if lag1[c] > MAX_LAG1 and result.noise[channel].rms_rel_calibrated > 10 * NOISE_FLOOR:
            out.append(f"the residuals of {channel} are strongly autocorrelated (lag-1 {lag1[c]:.2f} at "
                       f"{result.design.interval:g} s): the intervals understate the uncertainty; a larger "
                       "[calibration] interval spaces the compared points further apart")
    calibrated = set(result.values())
    for tc in result.study.spec.test_cases:
        fixed = sorted(calibrated & set(tc.overrides))
        if fixed:
            out.append(f"test case {tc.name} sets {', '.join(f'{k} = {tc.overrides[k]:g}' for k in fixed)} "
                       "absolutely (overrides), replacing the calibrated value; use factors (e.g. "
                       f"factors = {{ {fixed[0]} = 1.0 }}) to keep it relative to the calibration")
    return out
