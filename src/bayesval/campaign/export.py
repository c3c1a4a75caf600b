"""The campaign's tidy table: one row per sample × test case × metric, for the user's own tools.

Columns: ``sample``, ``test_case``, ``metric``, one per uncertain parameter (its sampled value),
``x_A`` (the abstract model's metric), ``x_I`` (the reference's) and ``d`` = |x_A − x_I| / |x_I|
(Eq. 4.1), as stored (NaN where a run failed). Written as CSV or Parquet, chosen by the extension.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from bayesval.errors import ParameterError

#: table formats by file extension
EXPORT_FORMATS = (".csv", ".parquet")


def check_export_path(path: str | Path, source: str = "--export") -> Path:
    """``path`` if its extension is one of :data:`EXPORT_FORMATS`, else a :class:`ParameterError`."""
    p = Path(path)
    if p.suffix.lower() not in EXPORT_FORMATS:
        raise ParameterError("export", str(path), f"unknown table format {p.suffix or '(no extension)'!r}: "
                             f"give a file ending in {' or '.join(EXPORT_FORMATS)}", source)
    return p


def tidy_table(ds: xr.Dataset):
    """The campaign Dataset ``ds`` (:func:`~bayesval.campaign.load_campaign`) as a pandas DataFrame,
    rows ordered by sample, test case, metric."""
    import pandas as pd

    samples, tcs, metrics = (ds[k].values for k in ("sample", "test_case", "metric"))
    ns, nt, nm = samples.size, tcs.size, metrics.size
    names = [n for n in str(ds.attrs.get("uncertain", "")).split(",") if n and n in ds]
    x_a = ds["x_A"].transpose("sample", "test_case", "metric").values
    x_i = np.broadcast_to(ds["x_I"].transpose("sample", "metric").values[:, None, :], (ns, nt, nm))
    d = ds["d"].transpose("sample", "test_case", "metric").values
    columns = {
        "sample": np.repeat(samples, nt * nm),
        "test_case": np.tile(np.repeat(tcs.astype(str), nm), ns),
        "metric": np.tile(metrics.astype(str), ns * nt),
        **{n: np.repeat(np.asarray(ds[n].values, float), nt * nm) for n in names},
        "x_A": x_a.reshape(-1),
        "x_I": x_i.reshape(-1),
        "d": d.reshape(-1),
    }
    return pd.DataFrame(columns)


def export_table(ds: xr.Dataset, path: str | Path) -> Path:
    """Write :func:`tidy_table` of ``ds`` to ``path`` (``.csv`` or ``.parquet``); return the path."""
    p = check_export_path(path)
    table = tidy_table(ds)
    if p.suffix.lower() == ".csv":
        table.to_csv(p, index=False, float_format="%.17g")
    else:
        table.to_parquet(p, index=False)
    return p
