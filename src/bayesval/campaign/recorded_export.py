"""Exporting reference runs as recorded runs: run files with another tool's channel names and units,
and the index table that :mod:`bayesval.campaign.recorded` reads (for tests, examples and benchmarks).

:data:`TRUCKSIM_STYLE` names the channels in the style of a TruckSim export (``AVz``, ``Ay``, ``Vx``,
``Fz_A1`` …) in its usual non-SI units (deg, deg/s, g, km/h, kN). It is an example of a foreign
export, not a preset of TruckSim's documented names.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import xarray as xr

from bayesval.campaign.recorded import FILE_COLUMN, MASS_COLUMNS, SI_UNITS, TIME_KEY, linear_conversion
from bayesval.vehicles.outputs import AXLES

#: bayesval variable -> (channel name, unit) of an export in the style of TruckSim
TRUCKSIM_STYLE: dict[str, tuple[str, str]] = {
    TIME_KEY: ("Time", "s"),
    "steer": ("Steer_L1", "deg"),
    "vx1": ("Vx", "km/h"),
    "yaw_rate1": ("AVz", "deg/s"),
    "yaw_rate2": ("AVz_2", "deg/s"),
    "ay1": ("Ay", "g"),
    "ay2": ("Ay_2", "g"),
    "articulation": ("Art_H", "deg"),
    "x_front_axle": ("X_A1", "m"),
    "y_front_axle": ("Y_A1", "m"),
    "x_rear_axle": ("X_A5", "m"),
    "y_rear_axle": ("Y_A5", "m"),
    **{f"fz_{a}": (f"Fz_A{k + 1}", "kN") for k, a in enumerate(AXLES)},
}


def channels_toml(channels: Mapping[str, tuple[str, str]] = TRUCKSIM_STYLE) -> str:
    """The ``[reference.channels]`` table of a study for ``channels``."""
    rows = [f'{key} = {{ name = "{name}", unit = "{unit}" }}' for key, (name, unit) in channels.items()]
    return "[reference.channels]\n" + "\n".join(rows) + "\n"


def _from_si(values: np.ndarray, key: str, unit: str) -> np.ndarray:
    scale, offset = linear_conversion(unit, SI_UNITS[key])
    return (np.asarray(values, float) - offset) / scale


def export_runs(run: xr.Dataset, values: Mapping[str, np.ndarray], out_dir: str | Path, *,
                channels: Mapping[str, tuple[str, str]] = TRUCKSIM_STYLE,
                formats: Sequence[str] = ("mf4", "csv"), step: float | None = None,
                masses: bool = True, index: str = "index.csv", prefix: str = "run") -> Path:
    """Write each sample of the (sample, time) reference ``run`` as a run file in ``out_dir`` with
    ``channels``' names and units, and the index ``out_dir/index`` (``file``, the parameter
    ``values`` per sample, and ``m_add1``, ``m_add2`` from the run when ``masses``); return its path.

    ``formats`` (``"csv"``, ``"parquet"``, ``"mf4"``) are used in turn, run after run; ``step`` [s]
    resamples the runs onto another uniform grid (linear interpolation), e.g. a 50 Hz logger.
    """
    import pandas as pd

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = np.asarray(run["time"].values, float)
    grid = t if step is None else np.linspace(t[0], t[-1], int(round((t[-1] - t[0]) / step)) + 1)
    n = run.sizes["sample"]
    rows = []
    for i in range(n):
        cols = {}
        for key, (name, unit) in channels.items():
            if key == TIME_KEY:
                continue
            y = np.asarray(run[key].values[i], float)
            cols[name] = _from_si(np.interp(grid, t, y) if step is not None else y, key, unit)
        tname, tunit = channels[TIME_KEY]
        time = _from_si(grid, TIME_KEY, tunit)
        fmt = formats[i % len(formats)]
        path = out / f"{prefix}{i:04d}.{fmt}"
        frame = pd.DataFrame(cols, index=pd.Index(time, name=tname))
        if fmt == "csv":
            frame.to_csv(path, float_format="%.17g")
        elif fmt == "parquet":
            frame.reset_index().to_parquet(path, index=False)
        elif fmt == "mf4":
            from asammdf import MDF

            mdf = MDF(version="4.10")
            mdf.append(frame, units={name: unit for key, (name, unit) in channels.items() if key != TIME_KEY})
            mdf.save(path, overwrite=True)
            mdf.close()
        else:
            raise ValueError(f"unknown format {fmt!r}: csv, parquet or mf4")
        row = {FILE_COLUMN: path.name, **{k: float(np.asarray(v)[i]) for k, v in values.items()}}
        if masses:
            row.update({k: float(run[k].values[i]) for k in MASS_COLUMNS})
        rows.append(row)
    index_path = out / index
    pd.DataFrame(rows).to_csv(index_path, index=False, float_format="%.17g")
    return index_path
