"""Relative differences d_x = |x_A − x_I| / |x_I| between abstract and reference metrics (thesis Eq. 4.1).

The thesis writes the denominator as x_I; its metrics are positive, and |x_I| keeps d ≥ 0 for any sign.
Guards (nothing is clipped or dropped silently):

- |x_I| ≤ ``zero_tolerance`` (finite x_I): a :class:`ZeroReferenceError` naming the metric and the
  sample, or, with ``on_zero="absolute"``, d = |x_A − x_I| flagged :data:`FLAG_ABSOLUTE`;
- d > 1 (more than 100 %, outside the thesis's [0, 1], §4.2) is kept and flagged :data:`FLAG_ABOVE_ONE`;
- a non-finite x_I or x_A (a diverged or failed run) gives d = NaN flagged :data:`FLAG_NONFINITE_REF` /
  :data:`FLAG_NONFINITE_ABS`; such samples are *excluded* and counted (:func:`summarise`);
- a reference run outside its model's validity envelope (wheel lift, rollover, tyre saturation on every
  axle of a unit, jack-knife: :mod:`bayesval.vehicles.reference.validity`) keeps its d, flagged
  :data:`FLAG_OUTSIDE_VALIDITY` and *excluded* (the default), or :data:`FLAG_OUTSIDE_VALIDITY_KEPT` and
  kept where the study says ``[differences] outside_validity = "keep"`` (:func:`mark_outside_validity`).
"""

from __future__ import annotations

import warnings
from typing import Literal

import numpy as np
import xarray as xr

from bayesval.errors import ParameterError

FLAG_NONFINITE_REF = 1  #: x_I is NaN/inf (reference run failed or metric undefined) → excluded
FLAG_NONFINITE_ABS = 2  #: x_A is NaN/inf (abstract run failed or metric undefined) → excluded
FLAG_ABOVE_ONE = 4  #: d > 1, kept
FLAG_ABSOLUTE = 8  #: |x_I| ≈ 0, d is the absolute difference |x_A − x_I| (fallback), kept
FLAG_OUTSIDE_VALIDITY = 16  #: reference run outside its validity envelope → excluded
FLAG_OUTSIDE_VALIDITY_KEPT = 32  #: reference run outside its validity envelope, kept by the study's option
FLAG_EXCLUDED = FLAG_NONFINITE_REF | FLAG_NONFINITE_ABS | FLAG_OUTSIDE_VALIDITY

FLAG_MEANINGS = {
    FLAG_NONFINITE_REF: "nonfinite_reference",
    FLAG_NONFINITE_ABS: "nonfinite_abstract",
    FLAG_ABOVE_ONE: "d_above_one",
    FLAG_ABSOLUTE: "absolute_fallback",
    FLAG_OUTSIDE_VALIDITY: "outside_validity",
    FLAG_OUTSIDE_VALIDITY_KEPT: "outside_validity_kept",
}


class ZeroReferenceError(ParameterError):
    """|x_I| is at or near zero, so the relative difference of Eq. 4.1 is undefined."""


def relative_difference(
    x_a: xr.DataArray,
    x_i: xr.DataArray,
    *,
    zero_tolerance: float = 1e-9,
    on_zero: Literal["error", "absolute"] = "error",
) -> tuple[xr.DataArray, xr.DataArray]:
    """d = |x_A − x_I| / |x_I| (Eq. 4.1, dimensionless) and its int8 ``flags`` (bits as above).

    ``x_a`` and ``x_i`` broadcast against each other (e.g. x_A (sample, test_case, metric) against
    x_I (sample, metric)); they need a ``metric`` and a ``sample`` dimension for error messages.
    """
    x_a, x_i = xr.broadcast(x_a, x_i)
    a = x_a.values.astype(float)
    i = x_i.values.astype(float)
    bad_i = ~np.isfinite(i)
    bad_a = ~np.isfinite(a)
    near_zero = ~bad_i & (np.abs(np.where(bad_i, 1.0, i)) <= zero_tolerance)
    if near_zero.any() and on_zero == "error":
        pos = np.argwhere(near_zero)[0]
        where = {dim: x_i[dim].values[p] for dim, p in zip(x_i.dims, pos, strict=True) if dim in x_i.coords}
        metric, sample = where.get("metric", "?"), where.get("sample", "?")
        raise ZeroReferenceError(
            f"x_I[{metric}]",
            float(i[tuple(pos)]),
            f"reference metric is within {zero_tolerance:g} of zero at sample {sample}, "
            "so d = |x_A - x_I|/|x_I| "
            f'is undefined ({int(near_zero.sum())} such value(s)); set [differences] on_zero = "absolute" '
            "to use the absolute difference there",
            "campaign",
        )
    with np.errstate(divide="ignore", invalid="ignore"):
        diff = np.abs(a - i)
        d = np.where(near_zero, diff, diff / np.abs(i))
    d = np.where(bad_i | bad_a, np.nan, d)
    flags = (
        bad_i * FLAG_NONFINITE_REF
        | bad_a * FLAG_NONFINITE_ABS
        | near_zero * FLAG_ABSOLUTE
        | (np.nan_to_num(d, nan=0.0) > 1.0) * FLAG_ABOVE_ONE
    ).astype(np.int8)
    attrs = {"units": "1", "long_name": "relative difference |x_A - x_I| / |x_I| (thesis Eq. 4.1)"}
    flag_attrs = {"flag_masks": list(FLAG_MEANINGS), "flag_meanings": " ".join(FLAG_MEANINGS.values())}
    return (
        xr.DataArray(d, dims=x_a.dims, coords=x_a.coords, attrs=attrs),
        xr.DataArray(flags, dims=x_a.dims, coords=x_a.coords, attrs=flag_attrs),
    )


def mark_outside_validity(flags: xr.DataArray, outside: np.ndarray, keep: bool = False) -> xr.DataArray:
    """``flags`` with the samples whose reference run is ``outside`` (sample,) its validity envelope
    marked: :data:`FLAG_OUTSIDE_VALIDITY` (excluded from d), or :data:`FLAG_OUTSIDE_VALIDITY_KEPT`
    with ``keep``."""
    bit = FLAG_OUTSIDE_VALIDITY_KEPT if keep else FLAG_OUTSIDE_VALIDITY
    mark = xr.DataArray(np.where(np.asarray(outside, bool), bit, 0).astype(np.int8), dims="sample",
                        coords={"sample": flags["sample"]} if "sample" in flags.coords else None)
    out = (flags | mark).astype(np.int8).transpose(*flags.dims)
    out.attrs = flags.attrs
    return out


def summarise(d: xr.DataArray, flags: xr.DataArray) -> xr.Dataset:
    """Per (test case, metric) summary of d over samples: mean, sd (ddof 1), min, max over the included
    samples, with the counts ``n`` included, ``excluded`` (non-finite or outside the reference's
    validity envelope), ``above_one``, ``absolute`` and ``outside_validity`` (excluded or kept)."""
    f = flags.values
    excluded = (f & FLAG_EXCLUDED) != 0
    dd = d.where(~excluded)
    other = [dim for dim in d.dims if dim != "sample"]
    n = (~excluded).sum(axis=d.dims.index("sample"))
    with warnings.catch_warnings():  # all-excluded columns give NaN, on purpose
        warnings.simplefilter("ignore", RuntimeWarning)
        out = xr.Dataset(
            {
                "mean": dd.mean("sample"),
                "sd": dd.std("sample", ddof=1),
                "min": dd.min("sample"),
                "max": dd.max("sample"),
            }
        )
    out["n"] = (other, np.asarray(n))
    for name, bit in (
        ("excluded", FLAG_EXCLUDED),
        ("above_one", FLAG_ABOVE_ONE),
        ("absolute", FLAG_ABSOLUTE),
        ("outside_validity", FLAG_OUTSIDE_VALIDITY | FLAG_OUTSIDE_VALIDITY_KEPT),
    ):
        out[name] = (flags & bit).astype(bool).sum("sample")
    return out
