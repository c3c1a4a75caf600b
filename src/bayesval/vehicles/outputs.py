"""The common output schema of every vehicle simulation: an ``xarray.Dataset`` with dims
(sample, time), SI units in each variable's ``attrs["units"]``.

Both models write at least the variables below (the ``bayesval simulate`` CSV columns), and may add
those of :data:`OPTIONAL_VARIABLES` (the CSV then carries them too). Positions are
in the ground frame (x forward at t = 0, y to the left); yaw rates and articulation are positive
counter-clockwise; ``ay*`` is the lateral acceleration of the unit's CoG in the unit frame.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

AXLES = ("11", "12", "21", "22", "23")

#: default fixed integration step [s] of both models (see the step-halving test).
DEFAULT_DT = 0.01

#: name -> (units, long name)
VARIABLES: dict[str, tuple[str, str]] = {
    "steer": ("rad", "road-wheel steering angle delta"),
    "vx1": ("m/s", "tractor longitudinal speed"),
    "yaw_rate1": ("rad/s", "tractor yaw rate"),
    "yaw_rate2": ("rad/s", "semitrailer yaw rate"),
    "ay1": ("m/s^2", "tractor CoG lateral acceleration"),
    "ay2": ("m/s^2", "semitrailer CoG lateral acceleration"),
    "articulation": ("rad", "articulation angle psi1 - psi2"),
    "x_front_axle": ("m", "tractor front-axle midpoint, ground x"),
    "y_front_axle": ("m", "tractor front-axle midpoint, ground y"),
    "x_rear_axle": ("m", "rearmost semitrailer-axle midpoint, ground x"),
    "y_rear_axle": ("m", "rearmost semitrailer-axle midpoint, ground y"),
    **{f"fz_{a}": ("N", f"normal force on axle {a} (sum of its wheels)") for a in AXLES},
}

#: axle groups of the lateral load-transfer ratios: steer (11), drive (12), tridem (21–23)
AXLE_GROUPS = ("steer", "drive", "tridem")

#: name -> (units, long name) of time series a model may add (the reference's lateral speed, roll and
#: load transfer; both models' steer-axle lateral force); a run CSV carries those its run has
OPTIONAL_VARIABLES: dict[str, tuple[str, str]] = {
    "fy_11": ("N", "steer-axle lateral force (sum of its wheels, wheel frame, positive to the left)"),
    "vy1": ("m/s", "tractor lateral speed at O1 (tractor frame)"),
    "roll1": ("rad", "tractor sprung-mass roll angle (positive: leaning right)"),
    "roll2": ("rad", "semitrailer sprung-mass roll angle (positive: leaning right)"),
    **{f"ltr_{g}": ("1", f"{g} axle group lateral load-transfer ratio sum(Fz_right - Fz_left) / sum(Fz)")
       for g in AXLE_GROUPS},
}


def make_dataset(t: np.ndarray, data: dict[str, np.ndarray], *, model: str,
                 extra_units: dict[str, tuple[str, str]] | None = None,
                 attrs: dict | None = None, failed: np.ndarray | None = None,
                 failure_reason: list[str] | None = None) -> xr.Dataset:
    """Assemble a (sample, time) Dataset with units; ``data`` values have shape (n_sample, n_time).

    ``failed`` (bool, per sample) and ``failure_reason`` (str, per sample, "" when fine) mark
    samples whose integration diverged; their time series are NaN after the failure.
    """
    meta = {**VARIABLES, **OPTIONAL_VARIABLES, **(extra_units or {})}
    n = next(iter(data.values())).shape[0]
    ds = xr.Dataset(
        {k: (("sample", "time"), np.asarray(v, dtype=float),
             {"units": meta.get(k, ("", ""))[0], "long_name": meta.get(k, ("", k))[1]})
         for k, v in data.items()},
        coords={"time": ("time", np.asarray(t, dtype=float), {"units": "s"}), "sample": np.arange(n)},
        attrs={"model": model, **(attrs or {})},
    )
    ds["failed"] = ("sample", np.zeros(n, bool) if failed is None else np.asarray(failed, bool))
    ds["failure_reason"] = ("sample", np.array(failure_reason if failure_reason is not None else [""] * n,
                                               dtype=object))
    return ds
