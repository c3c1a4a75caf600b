"""Campaign storage: one netCDF file per chunk of samples, a manifest, atomic writes, resume.

Layout of an output folder (see ``docs/campaign.md``)::

    manifest.json              study (as validated), fingerprint, sample count, chunk size, chunk
                               ranges, the sample indices whose time series are kept
    nominal.nc                 the deterministic nominal run (e.g. p = 0): x_I, x_A, d, flags without
                               a sample dimension, and its full time series
    chunks/chunk-000000.nc     samples [start, stop): x_I, x_A, d, flags, sampled parameters, failure
                               flags, and the full time series of the kept samples of the chunk

A time series variable ``v`` of model ``m`` ("reference" or a test-case name) is stored as
``m__v`` with dims (ts_sample, time); :func:`load_timeseries` gives it back as (sample, time).

Each file is written to a temporary name in the same folder and renamed into place (``os.replace``,
atomic on POSIX), so a killed campaign never leaves a half-written chunk: a chunk file exists
completely or not at all, and ``--resume`` recomputes exactly the missing ones.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from bayesval import __version__
from bayesval.campaign.config import Study
from bayesval.campaign.runner import ChunkResult
from bayesval.errors import ParameterError

ENGINE = "netcdf4"
MANIFEST = "manifest.json"
NOMINAL = "nominal.nc"
CHUNK_DIR = "chunks"
SEP = "__"  # model__variable for stored time series
TS_SAMPLE = "ts_sample"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class Layout:
    """Chunking of a campaign: ``chunks[k] = (start, stop)`` sample ranges, and the kept time series."""

    n_samples: int
    chunk_size: int
    timeseries_samples: tuple[int, ...]

    @property
    def chunks(self) -> list[tuple[int, int]]:
        return [
            (s, min(s + self.chunk_size, self.n_samples)) for s in range(0, self.n_samples, self.chunk_size)
        ]


def chunk_path(out_dir: Path, k: int) -> Path:
    return Path(out_dir) / CHUNK_DIR / f"chunk-{k:06d}.nc"


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _clean_attrs(attrs: dict) -> dict:
    return {
        k: (json.dumps(v) if isinstance(v, dict | list | tuple | bool) else v)
        for k, v in attrs.items()
        if v is not None
    }


def _variable(var: xr.Variable) -> xr.Variable:
    """A netCDF-writable copy: object (string) arrays as fixed-width str, attrs serialisable."""
    data = var.values.astype(str) if var.dtype == object else var.values
    return xr.Variable(var.dims, data, _clean_attrs(var.attrs))


def _flatten(result: ChunkResult) -> xr.Dataset:
    """Results and time series in one Dataset: time series variable ``v`` of model ``m`` becomes
    ``m__v`` with dims (ts_sample, time); one write, one file."""
    variables = {name: _variable(var) for name, var in result.results.variables.items()}
    ts_attrs = {}
    for model, ts in result.timeseries.items():
        ts_attrs[model] = _clean_attrs(ts.attrs)
        for name, var in ts.variables.items():
            v = _variable(var)
            v.dims = tuple(TS_SAMPLE if dim == "sample" else dim for dim in v.dims)
            if name == "sample":
                variables[TS_SAMPLE] = v
            elif name == "time":
                variables["time"] = v
            else:
                variables[f"{model}{SEP}{name}"] = v
    coords = [c for c in (*result.results.coords, TS_SAMPLE, "time") if c in variables]
    ds = xr.Dataset(
        {k: v for k, v in variables.items() if k not in coords},
        coords={k: variables[k] for k in coords},
        attrs=_clean_attrs(result.results.attrs),
    )
    ds.attrs["timeseries_models"] = ",".join(result.timeseries)
    ds.attrs["timeseries_attrs"] = json.dumps(ts_attrs)
    return ds


def write_result(path: Path, result: ChunkResult, attrs: dict | None = None) -> None:
    """Write ``result`` atomically to ``path`` (temporary file in the same folder, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    ds = _flatten(result)
    ds.attrs.update(attrs or {})
    ds.to_netcdf(tmp, mode="w", engine=ENGINE)
    with open(tmp, "rb+") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _split(ds: xr.Dataset) -> tuple[xr.Dataset, dict[str, xr.Dataset]]:
    """Inverse of :func:`_flatten`: (results, {model: time series})."""
    models = [m for m in str(ds.attrs.get("timeseries_models", "")).split(",") if m]
    ts_attrs = json.loads(ds.attrs.get("timeseries_attrs", "{}"))
    series = {}
    for model in models:
        names = [n for n in ds.data_vars if n.startswith(model + SEP)]
        part = ds[names].rename({n: n[len(model) + len(SEP) :] for n in names})
        if TS_SAMPLE in part.dims:
            part = part.rename({TS_SAMPLE: "sample"})
        part.attrs = ts_attrs.get(model, {})
        series[model] = part
    ts_names = [n for n in ds.data_vars if SEP in n]
    results = ds.drop_vars(ts_names + [c for c in (TS_SAMPLE, "time") if c in ds.variables])
    results.attrs = {k: v for k, v in ds.attrs.items() if k not in ("timeseries_models", "timeseries_attrs")}
    return results, series


class CampaignStore:
    """The output folder of one campaign."""

    def __init__(self, out_dir: str | Path) -> None:
        self.out_dir = Path(out_dir)

    # -- manifest
    @property
    def manifest_path(self) -> Path:
        return self.out_dir / MANIFEST

    def read_manifest(self) -> dict:
        try:
            return json.loads(self.manifest_path.read_text())
        except FileNotFoundError:
            raise ParameterError("out", str(self.out_dir), "holds no campaign (no manifest.json)") from None
        except json.JSONDecodeError as exc:
            raise ParameterError(
                "out", str(self.manifest_path), f"manifest is not valid JSON: {exc}"
            ) from None

    def create(self, study: Study, layout: Layout) -> None:
        """Start a new campaign in an empty (or missing) folder."""
        if self.manifest_path.exists():
            raise ParameterError(
                "out",
                str(self.out_dir),
                "already holds a campaign: pass --resume to finish it (the same study), use another "
                f"--out, or delete {self.out_dir}",
            )
        (self.out_dir / CHUNK_DIR).mkdir(parents=True, exist_ok=True)
        manifest = {
            "format_version": FORMAT_VERSION,
            "bayesval_version": __version__,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "study_name": study.name,
            "study_source": study.source,
            "fingerprint": study.fingerprint(),
            "n_samples": layout.n_samples,
            "chunk_size": layout.chunk_size,
            "chunks": layout.chunks,
            "timeseries_samples": list(layout.timeseries_samples),
            "study": study.spec.model_dump(mode="json"),
        }
        _atomic_write_bytes(self.manifest_path, json.dumps(manifest, indent=1).encode())

    def open_for_resume(self, study: Study, chunk_size: int | None) -> Layout:
        """The stored layout, after checking the folder holds this very study."""
        m = self.read_manifest()
        if m.get("fingerprint") != study.fingerprint():
            raise ParameterError(
                "--resume",
                str(self.out_dir),
                f"the folder holds another study ({m.get('study_name')!r} with different "
                "settings, or computed by another version of the models) and resume needs the same "
                f"study file and code: use another --out, or delete {self.out_dir} to start afresh",
            )
        if m["n_samples"] != study.n_samples:
            raise ParameterError(
                "samples",
                study.n_samples,
                f"the campaign in {self.out_dir} has {m['n_samples']} samples; resume with those",
            )
        if chunk_size is not None and chunk_size != m["chunk_size"]:
            raise ParameterError(
                "chunk_size", chunk_size, f"the campaign in {self.out_dir} uses chunks of {m['chunk_size']}"
            )
        self.remove_temporaries()
        return Layout(m["n_samples"], m["chunk_size"], tuple(m["timeseries_samples"]))

    def remove_temporaries(self) -> None:
        for folder in (self.out_dir, self.out_dir / CHUNK_DIR):
            for tmp in folder.glob(".*.tmp-*"):
                tmp.unlink(missing_ok=True)

    def is_empty(self) -> bool:
        """No chunk of Monte Carlo samples is stored (whatever the manifest says; the nominal run is
        one sample, recomputed in no time)."""
        return not any((self.out_dir / CHUNK_DIR).glob("chunk-*.nc"))

    def discard(self, remove_folder: bool = False) -> None:
        """Remove what a campaign that stored no chunk wrote (manifest, nominal run, temporaries, the
        empty ``chunks`` folder), and with ``remove_folder`` the folder itself if it is then empty;
        other files are never touched."""
        self.remove_temporaries()
        self.manifest_path.unlink(missing_ok=True)
        (self.out_dir / NOMINAL).unlink(missing_ok=True)
        for folder in (self.out_dir / CHUNK_DIR, *((self.out_dir,) if remove_folder else ())):
            try:
                folder.rmdir()  # only if empty
            except OSError:
                pass

    # -- chunks
    def done(self, layout: Layout) -> set[int]:
        """Indices of chunks whose file exists (complete, thanks to the atomic rename)."""
        return {k for k in range(len(layout.chunks)) if chunk_path(self.out_dir, k).exists()}

    def write_chunk(self, k: int, result: ChunkResult) -> None:
        write_result(chunk_path(self.out_dir, k), result, {"chunk": k})

    def write_nominal(self, result: ChunkResult) -> None:
        write_result(self.out_dir / NOMINAL, _squeeze_sample(result), {"nominal": 1})

    def has_nominal(self) -> bool:
        return (self.out_dir / NOMINAL).exists()


def _squeeze_sample(result: ChunkResult) -> ChunkResult:
    return ChunkResult(
        result.results.isel(sample=0, drop=True),
        {k: v.isel(sample=0, drop=True) for k, v in result.timeseries.items()},
    )


# --------------------------------------------------------------------------------------- loading
def _results_of(path: Path) -> xr.Dataset:
    return _split(xr.load_dataset(path, engine=ENGINE))[0]


def load_campaign(out_dir: str | Path, *, allow_partial: bool = False) -> xr.Dataset:
    """All chunks of a campaign as one Dataset: ``x_I`` (sample, metric), ``x_A``, ``d``, ``flags``
    (sample, test_case, metric), the sampled parameters (sample), failure flags and reasons, and
    ``epsilon`` (metric) [fraction]. Missing chunks raise unless ``allow_partial``."""
    store = CampaignStore(out_dir)
    m = store.read_manifest()
    layout = Layout(m["n_samples"], m["chunk_size"], tuple(m["timeseries_samples"]))
    have = sorted(store.done(layout))
    missing = sorted(set(range(len(layout.chunks))) - set(have))
    if missing and not allow_partial:
        raise ParameterError(
            "out",
            str(out_dir),
            f"campaign incomplete: {len(missing)} of {len(layout.chunks)} chunks missing "
            f"(first: {missing[0]}); run it again with --resume",
        )
    if not have:
        raise ParameterError("out", str(out_dir), "no chunk has been written yet")
    parts = [_results_of(chunk_path(store.out_dir, k)) for k in have]
    ds = xr.concat(parts, dim="sample", join="exact", combine_attrs="drop")
    eps = {**{k: v["epsilon"] for k, v in m["study"]["metrics"].items()},
           **{f"{man.get('label') or man['name']}/{k}": v["epsilon"]  # [[manoeuvres]]: <label>/<metric>
              for man in m["study"].get("manoeuvres", []) for k, v in man["metrics"].items()}}
    ds["epsilon"] = (
        "metric",
        [float(eps[k]) for k in ds["metric"].values],
        {"units": "1", "long_name": "limit epsilon of the relative difference (Table 5.4)"},
    )
    ds.attrs = {
        "study_name": m["study_name"],
        "fingerprint": m["fingerprint"],
        "n_samples": m["n_samples"],
        "complete": int(not missing),
        "seed": m["study"]["seed"],
        "dt": float(m["study"]["dt"]),
        "uncertain": ",".join(m["study"]["uncertain"]),
    }
    return ds


def load_nominal(out_dir: str | Path) -> xr.Dataset:
    """The nominal run's x_I (metric), x_A, d, flags (test_case, metric) and parameter values."""
    return _results_of(Path(out_dir) / NOMINAL)


def load_timeseries(out_dir: str | Path, model: str = "reference", *, nominal: bool = False) -> xr.Dataset:
    """Stored full time series of ``model`` ("reference" or a test-case name): the nominal run (time,)
    with ``nominal=True``, else the kept Monte Carlo samples (sample, time) of all chunks."""
    out_dir = Path(out_dir)
    paths = [out_dir / NOMINAL] if nominal else sorted((out_dir / CHUNK_DIR).glob("chunk-*.nc"))
    parts = []
    for path in paths:
        with xr.open_dataset(path, engine=ENGINE) as ds:
            if model in str(ds.attrs.get("timeseries_models", "")).split(","):
                parts.append(_split(ds.load())[1][model])
    if not parts:
        raise ParameterError("model", model, f"no stored time series for this model in {out_dir}")
    return parts[0] if nominal else xr.concat(parts, dim="sample")


def timeseries_indices(study: Study, samples_first_param: np.ndarray) -> tuple[int, ...]:
    """The sample indices whose full time series are kept (``[timeseries] samples``)."""
    from bayesval.campaign.sampling import spread_indices

    choice = study.spec.timeseries.samples
    if choice == "all":
        return tuple(range(study.n_samples))
    if choice == "none":
        return ()
    if isinstance(choice, list):
        return tuple(sorted({int(k) for k in choice if k < study.n_samples}))
    return tuple(int(k) for k in spread_indices(samples_first_param, study.spec.timeseries.spread))
