"""Highest-density intervals of posterior draws and their Monte Carlo error (§2.1.4)."""

from __future__ import annotations

import numpy as np


def hdi_of_draws(draws: np.ndarray, hdi_prob: float) -> tuple[float, float]:
    """Shortest interval holding ``hdi_prob`` of the draws (the same as ``arviz.hdi``)."""
    x = np.sort(np.asarray(draws, dtype=float).ravel())
    n = x.size
    k = int(np.floor(hdi_prob * n))
    widths = x[k:] - x[: n - k]
    i = int(np.argmin(widths))
    return float(x[i]), float(x[i + k])


def hdi_mcse(draws: np.ndarray, hdi_prob: float, n_batches_per_chain: int = 2) -> tuple[float, float]:
    """Monte Carlo standard error of the HDI bounds by batch means over contiguous batches within
    each chain (draws shaped (chain, draw)).

    The endpoints of a shortest interval converge at the rate n^(−1/3) (Kim & Pollard 1990, the
    "shorth"), not n^(−1/2): the full-sample standard error is the sd of the B batch HDIs times
    B^(−1/3). Checked against the spread of independent replicates in the tests (slightly
    conservative for skewed posteriors)."""
    x = np.asarray(draws, dtype=float)
    if x.ndim == 1:
        x = x[None, :]
    size = x.shape[1] // n_batches_per_chain
    if size < 50:
        return float("nan"), float("nan")
    bounds = np.array([hdi_of_draws(x[c, b * size:(b + 1) * size], hdi_prob)
                       for c in range(x.shape[0]) for b in range(n_batches_per_chain)])
    se = bounds.std(axis=0, ddof=1) / bounds.shape[0] ** (1.0 / 3.0)
    return float(se[0]), float(se[1])
