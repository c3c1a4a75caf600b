"""Which parameters the calibration manoeuvres identify (``docs/calibration.md``).

A parameter is reported identifiable when all of these hold:

- **precision**: its posterior sd is at most ``MAX_SD_REL`` of its size — sd/|mean| for a positive
  parameter, and for a load sensitivity k the sd of the coefficient factor 1 + k (r − 1) at the
  largest load change |r − 1| of the data;
- **the data, not the prior, determine it**: posterior contraction 1 − var_post/var_prior of at
  least ``MIN_CONTRACTION``;
- **separately from the others**: its variance inflation factor in the data's Fisher information
  (√VIF: how much the correlation with the other parameters widens its interval, the per-parameter
  form of the collinearity index of Brun, Reichert & Künsch 2001, Water Resour. Res. 37(4)) is at
  most ``MAX_SQRT_VIF``; with model error, a collinear parameter's estimate follows the model error,
  not the data;
- **not held by a bound**: its 95 % interval does not reach the edge of its support (a coefficient
  that vanishes at some load of the data).

Groups of up to three parameters whose collinearity index γ_K = 1/√λ_min(S̃_Kᵀ S̃_K) (S̃ the
sensitivities normalised per parameter) exceeds ``GROUP_GAMMA`` are reported as collinear: the
manoeuvres determine combinations of them only.
"""

from __future__ import annotations

import itertools

import numpy as np

MAX_SD_REL = 0.05
MIN_CONTRACTION = 0.9
MAX_SQRT_VIF = 30.0
GROUP_GAMMA = 20.0
MAX_GROUP = 3


def information_correlation(J: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """The data's Fisher information Σ_c w_c J_cᵀ J_c (J (C, N, p)) normalised to unit diagonal."""
    H = np.einsum("cnp,cnq,c->pq", J, J, weights)
    d = np.sqrt(np.diag(H))
    d = np.where(d > 0, d, np.inf)
    return H / np.outer(d, d)


def sqrt_vif(R: np.ndarray) -> np.ndarray:
    """√VIF_j = √[(R⁻¹)_jj] of the normalised information R (∞ where R is singular)."""
    vals, vecs = np.linalg.eigh(R)
    tiny = 1e-14 * max(float(vals.max()), 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = vecs**2 / np.where(vals > tiny, vals, 0.0)  # 0/0 (no weight on a null direction): NaN
    return np.sqrt(np.nansum(terms, axis=1))


def collinear_groups(R: np.ndarray, labels: tuple[str, ...]) -> list[tuple[tuple[str, ...], float]]:
    """Minimal groups (size 2…``MAX_GROUP``) with collinearity index above ``GROUP_GAMMA``."""
    found: list[tuple[tuple[int, ...], float]] = []
    p = len(labels)
    for size in range(2, min(MAX_GROUP, p) + 1):
        for K in itertools.combinations(range(p), size):
            if any(set(g) <= set(K) for g, _ in found):
                continue
            lam = np.linalg.eigvalsh(R[np.ix_(K, K)]).min()
            gamma = np.inf if lam <= 0 else 1.0 / np.sqrt(lam)
            if gamma > GROUP_GAMMA:
                found.append((K, float(gamma)))
    return [(tuple(labels[i] for i in K), g) for K, g in found]


def judge(*, sd_rel: float, contraction: float, vif: float, at_bound: bool) -> list[str]:
    """Reasons a parameter is not identifiable (empty: identifiable)."""
    reasons = []
    if not sd_rel <= MAX_SD_REL:
        reasons.append(f"imprecise: sd {100 * sd_rel:.3g} % of its size (limit {100 * MAX_SD_REL:g} %)")
    if not contraction >= MIN_CONTRACTION:
        reasons.append(f"prior-dominated: posterior contraction {contraction:.3g} "
                       f"(limit {MIN_CONTRACTION:g})")
    if not vif <= MAX_SQRT_VIF:
        reasons.append(f"collinear with other parameters: sqrt(VIF) = {vif:.3g} (limit {MAX_SQRT_VIF:g})")
    if at_bound:
        reasons.append("its interval reaches a bound where a cornering coefficient vanishes")
    return reasons
