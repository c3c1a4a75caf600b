"""Monte Carlo sampling of the uncertain parameters (thesis §4.2: payload drawn from U(0, 1), Fig. 5.2).

Reproducibility does not depend on chunking or on the number of workers: the value of sample ``i`` of
parameter ``name`` is drawn from its own stream, ``SeedSequence(seed, spawn_key=(crc32(name), i // BLOCK))``
— one stream per parameter and per fixed block of :data:`BLOCK` sample indices — and a chunk draws
the whole blocks it touches and keeps its indices. So sample ``i`` has the same value whatever the
chunk size, the worker count, the total sample count ``N`` and the other uncertain parameters.
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping

import numpy as np

from bayesval.campaign.config import DistributionSpec

#: samples per random stream; fixed, so the numbers never depend on the chunk size.
BLOCK = 1024


def _stream(seed: int, name: str, block: int) -> np.random.Generator:
    key = (zlib.crc32(name.encode()), int(block))
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=key)))


def draw_samples(
    uncertain: Mapping[str, DistributionSpec], indices: np.ndarray, seed: int
) -> dict[str, np.ndarray]:
    """Values of every uncertain parameter at the global sample ``indices`` (any order, any subset).

    Returns ``{name: float array shaped like indices}``; units are those of the parameter.
    """
    idx = np.asarray(indices, dtype=np.int64)
    if idx.size and idx.min() < 0:
        raise ValueError(f"sample indices must be >= 0, got {int(idx.min())}")
    out: dict[str, np.ndarray] = {}
    blocks = np.unique(idx // BLOCK)
    for name, spec in uncertain.items():
        dist = spec.frozen()
        values = np.empty(idx.shape, dtype=float)
        for b in blocks:
            drawn = np.asarray(dist.rvs(size=BLOCK, random_state=_stream(seed, name, b)), dtype=float)
            here = idx // BLOCK == b
            values[here] = drawn[idx[here] - b * BLOCK]
        out[name] = values
    return out


def spread_indices(values: np.ndarray, k: int) -> np.ndarray:
    """Indices of ``k`` samples spread over the range of ``values``: the samples nearest to the
    quantiles 0, 1/(k−1), …, 1 (sorted, without duplicates)."""
    v = np.asarray(values, dtype=float)
    if k <= 0 or v.size == 0:
        return np.zeros(0, dtype=np.int64)
    targets = np.quantile(v, np.linspace(0.0, 1.0, k)) if k > 1 else np.quantile(v, [0.5])
    picks = {int(np.argmin(np.abs(v - t))) for t in targets}
    return np.array(sorted(picks), dtype=np.int64)
