"""Sampling by sample index (chunk-free reproducibility) and the relative-difference guards of Eq. 4.1."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.stats
import xarray as xr

from bayesval.campaign.config import DistributionSpec
from bayesval.campaign.differences import (
    FLAG_ABOVE_ONE,
    FLAG_ABSOLUTE,
    FLAG_NONFINITE_ABS,
    FLAG_NONFINITE_REF,
    ZeroReferenceError,
    relative_difference,
    summarise,
)
from bayesval.campaign.sampling import BLOCK, draw_samples, spread_indices

UNC = {
    "payload_fraction": DistributionSpec(distribution="uniform"),
    "mu_road": DistributionSpec(distribution="truncnorm", args=[-2.0, 2.0], loc=0.9, scale=0.05),
}


def test_values_depend_on_sample_index_only():
    n = 2 * BLOCK + 300
    full = draw_samples(UNC, np.arange(n), seed=11)
    for size in (7, 100, BLOCK + 1):
        parts = [draw_samples(UNC, np.arange(a, min(a + size, n)), seed=11) for a in range(0, n, size)]
        for name in UNC:
            np.testing.assert_array_equal(np.concatenate([p[name] for p in parts]), full[name])
    idx = np.array([n - 1, 3, BLOCK, 0])
    some = draw_samples(UNC, idx, seed=11)
    for name in UNC:
        np.testing.assert_array_equal(some[name], full[name][idx])


def test_parameters_have_independent_streams_and_seed_matters():
    a = draw_samples(UNC, np.arange(500), seed=1)
    alone = draw_samples({"payload_fraction": UNC["payload_fraction"]}, np.arange(500), seed=1)
    np.testing.assert_array_equal(
        a["payload_fraction"], alone["payload_fraction"]
    )  # adding a parameter changes nothing
    b = draw_samples(UNC, np.arange(500), seed=2)
    assert not np.array_equal(a["payload_fraction"], b["payload_fraction"])
    assert abs(np.corrcoef(a["payload_fraction"], a["mu_road"])[0, 1]) < 0.15


def test_draws_follow_their_distribution():
    x = draw_samples(UNC, np.arange(4000), seed=5)
    assert scipy.stats.kstest(x["payload_fraction"], "uniform").pvalue > 1e-3
    assert scipy.stats.kstest(x["mu_road"], UNC["mu_road"].frozen().cdf).pvalue > 1e-3
    assert 0.8 <= x["mu_road"].min() and x["mu_road"].max() <= 1.0


def test_spread_indices_cover_the_range():
    v = draw_samples({"p": UNC["payload_fraction"]}, np.arange(1000), seed=3)["p"]
    idx = spread_indices(v, 5)
    assert idx.size == 5
    np.testing.assert_allclose(np.sort(v[idx]), np.quantile(v, np.linspace(0, 1, 5)), atol=0.01)
    assert v[idx].min() == v.min() and v[idx].max() == v.max()


def _arrays(x_a, x_i):
    x_a = xr.DataArray(
        np.asarray(x_a, float),
        dims=("sample", "metric"),
        coords={"sample": np.arange(len(x_a)) + 100, "metric": ["a", "b"]},
    )
    x_i = xr.DataArray(np.asarray(x_i, float), dims=("sample", "metric"), coords=x_a.coords)
    return x_a, x_i


def test_relative_difference_closed_form_and_flags():
    x_a, x_i = _arrays([[1.1, -2.0], [3.0, np.nan], [np.inf, 0.5]], [[1.0, -1.0], [1.0, 2.0], [1.0, np.nan]])
    d, flags = relative_difference(x_a, x_i)
    np.testing.assert_allclose(d.values[0], [0.1, 1.0])  # |x_A − x_I| / |x_I|, sign-safe
    assert d.values[1, 0] == pytest.approx(2.0)  # d > 1 kept, not clipped ...
    assert flags.values[1, 0] == FLAG_ABOVE_ONE  # ... and flagged
    assert np.isnan(d.values[1, 1]) and flags.values[1, 1] == FLAG_NONFINITE_ABS
    assert np.isnan(d.values[2, 0]) and flags.values[2, 0] == FLAG_NONFINITE_ABS
    assert flags.values[2, 1] == FLAG_NONFINITE_REF
    assert flags.values[0, 0] == 0 and flags.values[0, 1] == 0  # d == 1 is not "above one"


def test_zero_reference_metric_is_an_error_naming_metric_and_sample():
    x_a, x_i = _arrays([[1.0, 1.0], [1.0, 1.0]], [[1.0, 1.0], [1.0, 1e-12]])
    with pytest.raises(ZeroReferenceError) as info:
        relative_difference(x_a, x_i)
    assert info.value.field == "x_I[b]" and "sample 101" in str(info.value)
    d, flags = relative_difference(x_a, x_i, on_zero="absolute")
    assert d.values[1, 1] == pytest.approx(1.0 - 1e-12) and flags.values[1, 1] == FLAG_ABSOLUTE


def test_summary_counts_excluded_and_ignores_them():
    x_a, x_i = _arrays([[1.1, 1.0], [1.3, np.nan], [1.2, 5.0]], [[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]])
    d, flags = relative_difference(x_a, x_i)
    s = summarise(d, flags)
    assert float(s["mean"].sel(metric="a")) == pytest.approx(0.2)
    assert float(s["sd"].sel(metric="a")) == pytest.approx(0.1)
    assert int(s["excluded"].sel(metric="b")) == 1 and int(s["n"].sel(metric="b")) == 2
    assert int(s["above_one"].sel(metric="b")) == 1
    assert float(s["max"].sel(metric="b")) == pytest.approx(4.0)
