"""Inputs the abstract model takes from a reference run (thesis §4.2, §5.2.1)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import xarray as xr

from bayesval.vehicles.outputs import AXLES


@dataclass(frozen=True)
class DriveInputs:
    """Per-sample inputs of the abstract model.

    Attributes
    ----------
    t:      (n_time,) time grid [s]; must equal the abstract simulation's grid.
    vx:     (n_sample, n_time) tractor longitudinal speed profile [m/s].
    fz:     (n_sample, 5, n_time) axle normal forces [N], axles in ``AXLES`` order (11, 12, 21, 22, 23).
    m_add:  (n_sample, 2) added masses of tractor and semitrailer [kg],
            m_add,i = (ΣF_zi,new − ΣF_zi,old)/g from static axle loads with and without payload (§4.2).
    steer:  (n_sample, n_time) road-wheel angle δ [rad] the reference's driver produced in a
            closed-loop manoeuvre (``manoeuvre.closed_loop``), or ``None``: the abstract model then
            takes the manoeuvre's δ(t).
    """

    t: np.ndarray
    vx: np.ndarray
    fz: np.ndarray
    m_add: np.ndarray
    steer: np.ndarray | None = None

    @property
    def n_samples(self) -> int:
        return self.vx.shape[0]

    @classmethod
    def from_run(cls, run: xr.Dataset, closed_loop: bool = False) -> DriveInputs:
        """Take the inputs from a reference run Dataset: ``vx1``, ``fz_<axle>`` (sample, time),
        ``m_add1``, ``m_add2`` (sample) [kg] and, for a closed-loop manoeuvre (``closed_loop``), the
        per-sample ``steer`` (sample, time) [rad]. Any reference model (built-in, user class, recorded
        data) that provides these variables can drive the abstract model."""
        fz = np.stack([run[f"fz_{a}"].values for a in AXLES], axis=1)
        m_add = np.stack([run["m_add1"].values, run["m_add2"].values], axis=1)
        steer = None
        if closed_loop:
            steer = np.array(np.broadcast_to(run["steer"].values, run["vx1"].shape), dtype=float)
        return cls(t=run["time"].values, vx=run["vx1"].values, fz=fz, m_add=m_add, steer=steer)

    def subset(self, rows: np.ndarray) -> DriveInputs:
        """The inputs of the samples ``rows`` (an index or boolean mask)."""
        return DriveInputs(t=self.t, vx=self.vx[rows], fz=self.fz[rows], m_add=self.m_add[rows],
                           steer=None if self.steer is None else self.steer[rows])
