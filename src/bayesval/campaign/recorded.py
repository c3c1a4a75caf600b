"""Recorded runs as the reference model (thesis §4.1: the implementation model may be driving data):
runs exported from a simulation tool, a driving simulator or a test track, one file a run.

A study names them with ``[reference] model = "recorded"``, an ``index`` and a channel map::

    [reference]
    model = "recorded"
    index = "index.csv"                                  # relative to the study file
    [reference.channels]
    t = { name = "Time", unit = "s" }                   # the time channel
    yaw_rate1 = { name = "AVz_1", unit = "deg/s" }
    ay1 = { name = "Ay_1", unit = "g" }
    vx1 = { name = "Vx_1", unit = "km/h" }
    fz_11 = { name = "Fz_A1", unit = "kN" }
    ...

The index is a CSV table, one row a run: ``file`` (relative to the index), one column per uncertain
parameter of the study (e.g. ``payload_fraction``) and, optionally, ``m_add1``, ``m_add2`` [kg]. The
campaign's sample k is row k. A run file is CSV, Parquet or ASAM MDF4 (``.csv``, ``.parquet``,
``.mf4``/``.mdf``, read with pandas, pyarrow and asammdf). Every variable of
:data:`~bayesval.vehicles.outputs.VARIABLES` needs a channel but the steering angle (without one, the
manoeuvre's δ(t)); those of :data:`~bayesval.vehicles.outputs.OPTIONAL_VARIABLES` may have one.
Units convert with pint to bayesval's SI units, with ``g`` the standard gravity 9.80665 m/s² (no
channel of bayesval is a mass). A run sampled at another rate than the study's dt is resampled onto
the study's grid by linear interpolation, and its own step is kept per sample (``source_dt``).
Without ``m_add1``, ``m_add2`` in the index, the added masses (§4.2) are the unit's recorded static
axle load at the first grid time less the abstract model's unladen one (``[vehicle]``), over g.
"""

from __future__ import annotations

import functools
import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from bayesval.errors import ParameterError
from bayesval.manoeuvres import Manoeuvre
from bayesval.vehicles.outputs import AXLES, OPTIONAL_VARIABLES, VARIABLES, make_dataset

#: key of the time channel in ``[reference.channels]``
TIME_KEY = "t"
#: index column of the run file (relative to the index)
FILE_COLUMN = "file"
#: optional index columns: the added masses of tractor and semitrailer [kg] (§4.2)
MASS_COLUMNS = ("m_add1", "m_add2")
#: variables a recorded run must have a channel for (the steering angle defaults to the manoeuvre's)
REQUIRED = tuple(v for v in VARIABLES if v != "steer")
#: SI unit of every key of ``[reference.channels]``
SI_UNITS: dict[str, str] = {TIME_KEY: "s",
                             **{k: u for k, (u, _) in {**VARIABLES, **OPTIONAL_VARIABLES}.items()}}
#: run-file formats by file extension
FORMATS = {".csv": "CSV", ".parquet": "Parquet", ".mf4": "MDF4", ".mdf": "MDF4"}
#: relative difference of a run's step from the study's dt above which the run counts as resampled
RATE_TOLERANCE = 1e-6
#: axles of the tractor (unit 1) and of the semitrailer (unit 2), in ``AXLES`` order
UNIT_AXLES = (slice(0, 2), slice(2, 5))


# ------------------------------------------------------------------------------------------- units
@functools.cache
def unit_registry():
    """pint's default registry (built once per process: building it takes a while)."""
    import pint

    return pint.UnitRegistry()


def linear_conversion(unit: str, si: str) -> tuple[float, float]:
    """(scale, offset) with value [si] = scale · value [unit] + offset, from pint; ``g`` alone is the
    standard gravity. Raises ``ValueError`` with pint's reason when ``unit`` does not convert."""
    import pint

    ureg = unit_registry()
    text = re.sub(r"(?<![A-Za-z_])g(?![A-Za-z_0-9])", "g_0", unit.strip()) or si
    try:
        zero = ureg.Quantity(0.0, text).to(si).magnitude
        one = ureg.Quantity(1.0, text).to(si).magnitude
    except (pint.PintError, AttributeError, TypeError, ValueError, AssertionError) as exc:
        raise ValueError(f"cannot convert {unit!r} to {si}: {exc}") from None
    return float(one - zero), float(zero)


@dataclass(frozen=True)
class Channel:
    """One channel of a run file: the bayesval ``variable`` (or ``t``) it holds, its ``name`` in the
    file, its ``unit`` and the conversion to SI, value_SI = ``scale`` · value + ``offset``."""

    variable: str
    name: str
    unit: str
    scale: float
    offset: float

    def to_si(self, values: np.ndarray) -> np.ndarray:
        out = np.asarray(values, dtype=float)
        if self.scale != 1.0:
            out = out * self.scale
        return out + self.offset if self.offset else out


def channel_map(study) -> dict[str, Channel]:
    """The study's ``[reference.channels]`` as :class:`Channel` objects, checked: every key a
    bayesval variable or ``t``, every required variable mapped, every unit convertible to SI (an
    error names the study key, the unit and pint's reason)."""
    given = study.spec.reference.channels
    for key, spec in given.items():
        if key not in SI_UNITS:
            raise study.error(("reference", "channels", key), spec.name,
                              f"not a bayesval variable; the channels are {TIME_KEY!r} and "
                              f"{sorted(set(SI_UNITS) - {TIME_KEY})}")
    missing = [k for k in (TIME_KEY, *REQUIRED) if k not in given]
    if missing:
        raise study.error(("reference", "channels"), None,
                          f"no channel for {missing} (each as {{ name = \"...\", unit = \"...\" }}; "
                          f"{TIME_KEY!r} is the time channel)")
    out = {}
    for key, spec in given.items():
        try:
            scale, offset = linear_conversion(spec.unit, SI_UNITS[key])
        except ValueError as exc:
            raise study.error(("reference", "channels", key, "unit"), spec.unit,
                              f"channel {spec.name!r} of {key}: {exc}") from None
        out[key] = Channel(key, spec.name, spec.unit or SI_UNITS[key], scale, offset)
    return out


# ------------------------------------------------------------------------------------------- index
@dataclass(frozen=True)
class RecordedIndex:
    """The index table: the run files (resolved), the uncertain parameters' values per run and the
    added masses (n, 2) [kg] when the index gives them."""

    path: Path
    files: tuple[Path, ...]
    values: dict[str, np.ndarray]
    m_add: np.ndarray | None

    @property
    def n_runs(self) -> int:
        return len(self.files)

    def digest(self) -> str:
        """SHA-256 of the index and of each run file's size and modification time (for ``--resume``)."""
        h = hashlib.sha256(self.path.read_bytes())
        for f in self.files:
            st = f.stat()
            h.update(f"{f}:{st.st_size}:{st.st_mtime_ns}".encode())
        return h.hexdigest()


def read_index(study) -> RecordedIndex:
    """Read and check the study's index: the ``file`` column, a numeric column per uncertain
    parameter, ``m_add1``/``m_add2`` both or neither, each file present with a known extension."""
    import pandas as pd

    ref = study.spec.reference
    if ref.index is None:
        raise study.error(("reference", "index"), None,
                          "recorded runs need an index table (index = \"index.csv\", relative to the study)")
    path = Path(ref.index)
    if not path.is_absolute() and study.base_dir is not None:
        path = study.base_dir / path
    try:
        table = pd.read_csv(path, skipinitialspace=True, comment="#")
    except FileNotFoundError:
        raise study.error(("reference", "index"), ref.index, f"no such index file {path}") from None
    except (OSError, ValueError) as exc:  # unreadable, empty or not CSV
        raise study.error(("reference", "index"), ref.index, f"cannot read the index {path}: {exc}") from None
    source = str(path)
    table.columns = [str(c).strip() for c in table.columns]
    needed = [FILE_COLUMN, *study.spec.uncertain]
    missing = [c for c in needed if c not in table.columns]
    if missing:
        raise ParameterError(missing[0], None, f"the index has no column {missing[0]!r} (it needs {needed}"
                             f"{' and optionally ' + str(list(MASS_COLUMNS))}; it has {list(table.columns)})",
                             source)
    if len(table) == 0:
        raise ParameterError(FILE_COLUMN, None, "the index lists no run", source)
    masses = [c for c in MASS_COLUMNS if c in table.columns]
    if len(masses) == 1:
        other = next(c for c in MASS_COLUMNS if c not in masses)
        raise ParameterError(other, None, f"the index gives {masses[0]} but not {other}: give both or "
                             "neither", source)

    def numeric(col: str) -> np.ndarray:
        values = pd.to_numeric(table[col], errors="coerce").to_numpy(dtype=float)
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            k = int(bad[0])
            raise ParameterError(col, table[col].iloc[k], f"row {k + 1} of the index (file "
                                 f"{table[FILE_COLUMN].iloc[k]!r}): not a finite number", source)
        return values

    values = {name: numeric(name) for name in study.spec.uncertain}
    m_add = np.stack([numeric(c) for c in MASS_COLUMNS], axis=1) if masses else None
    files = []
    for k, name in enumerate(table[FILE_COLUMN].astype(str)):
        f = Path(name.strip())
        f = f if f.is_absolute() else path.parent / f
        if f.suffix.lower() not in FORMATS:
            raise ParameterError(FILE_COLUMN, name, f"row {k + 1} of the index: unknown run-file format "
                                 f"{f.suffix or '(no extension)'}; known: {sorted(FORMATS)}", source)
        if not f.is_file():
            raise ParameterError(FILE_COLUMN, name, f"row {k + 1} of the index: no such run file {f}", source)
        files.append(f)
    return RecordedIndex(path, tuple(files), values, m_add)


# ------------------------------------------------------------------------------------------ reading
#: raw channels of a run file by bayesval key: (own time stamps or None, values)
Raw = dict[str, tuple[np.ndarray | None, np.ndarray]]


def read_channels(path: Path, channels: dict[str, Channel]) -> Raw:
    """The raw channels of one run file, by bayesval key: (time stamps, values), the time stamps
    ``None`` where the channel shares the time channel (CSV, Parquet; MDF4 gives each channel its
    own, in the time channel's unit, where it differs). A channel the file lacks is an error naming
    file and channel."""
    kind = FORMATS[path.suffix.lower()]
    names = {c.name for c in channels.values()}
    if kind == "MDF4":
        return _read_mdf(path, channels)
    try:
        if kind == "CSV":
            import pandas as pd

            frame = pd.read_csv(path, usecols=lambda c: c in names, comment="#")
            columns = {c: frame[c].to_numpy() for c in frame.columns}
        else:
            import pyarrow.parquet as pq

            have = set(pq.read_schema(path).names)
            columns = {c: col.to_numpy() for c, col in
                       zip(sorted(names & have), pq.read_table(path, columns=sorted(names & have)).columns,
                           strict=True)}
    except (OSError, ValueError) as exc:
        raise ParameterError("file", str(path), f"cannot read this {kind} run file: {exc}",
                             str(path)) from None
    out = {}
    for key, ch in channels.items():
        if ch.name not in columns:
            raise _missing(path, ch, sorted(columns))
        out[key] = (None, _numeric(columns[ch.name], path, ch))
    return out


def _read_mdf(path: Path, channels: dict[str, Channel]) -> Raw:
    from asammdf import MDF

    try:
        mdf = MDF(path)
    except Exception as exc:  # asammdf raises many kinds on a file that is not MDF
        raise ParameterError("file", str(path), f"cannot read this MDF4 run file: {exc}", str(path)) from None
    with mdf:
        have = mdf.channels_db
        for ch in channels.values():
            if ch.name not in have:
                raise _missing(path, ch, sorted(have))
        keys = list(channels)
        signals = mdf.select([channels[k].name for k in keys], copy_master=False)
        master = np.asarray(signals[keys.index(TIME_KEY)].timestamps, float)
        out = {}
        for k, sig in zip(keys, signals, strict=True):
            stamps = np.asarray(sig.timestamps, float)
            shared = stamps is master or (stamps.size == master.size and np.array_equal(stamps, master))
            out[k] = (None if shared else stamps, _numeric(sig.samples, path, channels[k]))
        return out


def _missing(path: Path, ch: Channel, have: list[str]) -> ParameterError:
    shown = ", ".join(have[:12]) + (f", … ({len(have)} in all)" if len(have) > 12 else "")
    return ParameterError(f"reference.channels.{ch.variable}", ch.name,
                          f"the run file has no channel {ch.name!r} (it has {shown})", str(path))


def _numeric(values: np.ndarray, path: Path, ch: Channel) -> np.ndarray:
    try:
        return np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"reference.channels.{ch.variable}", ch.name,
                             "the channel is not numeric", str(path)) from None


def check_time(t: np.ndarray, grid: np.ndarray, path: Path, ch: Channel) -> None:
    """The time stamps [s] are finite, strictly increasing and cover the manoeuvre's grid."""
    field = f"reference.channels.{ch.variable}"
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise ParameterError(field, ch.name, f"the time channel is not finite at row {bad[0] + 1}", str(path))
    step = np.diff(t)
    back = np.flatnonzero(step <= 0)
    if back.size:
        k = int(back[0])
        raise ParameterError(field, ch.name, "the time channel is not strictly increasing: "
                             f"t = {t[k + 1]:.6g} s follows t = {t[k]:.6g} s (row {k + 2})", str(path))
    tol = 1e-6 * (grid[1] - grid[0]) if grid.size > 1 else 1e-9
    if t.size < 2 or t[0] > grid[0] + tol or t[-1] < grid[-1] - tol:
        raise ParameterError(field, ch.name, f"the run spans t = {t[0]:.6g} … {t[-1]:.6g} s, shorter than "
                             f"the manoeuvre's {grid[0]:g} … {grid[-1]:g} s", str(path))


def resample(t: np.ndarray, values: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """``values`` at time stamps ``t`` on ``grid`` by linear interpolation (taken as they are when
    ``t`` is the grid)."""
    if t.size == grid.size and np.array_equal(t, grid):
        return values
    return np.interp(grid, t, values)


def resampled(steps: np.ndarray, dt: float) -> np.ndarray:
    """Which runs of own steps ``steps`` [s] were resampled onto a grid of ``dt`` [s]."""
    steps = np.asarray(steps, float)
    return np.abs(steps - dt) > RATE_TOLERANCE * dt


def resampled_note(ds) -> str:
    """For recorded reference runs sampled at another step than the study's: how many, at which
    steps, resampled onto the study's grid ("" when none was). ``ds``: the campaign Dataset."""
    if "source_dt_reference" not in ds:
        return ""
    steps = np.asarray(ds["source_dt_reference"].values, float)
    dt = float(ds.attrs.get("dt", np.nan))
    which = resampled(steps, dt)
    if not which.any():
        return ""
    rates = ", ".join(f"{s:g} s" for s in np.unique(np.round(steps[which], 12)))
    return (f"{int(which.sum())} of {steps.size} recorded reference runs were sampled at another step "
            f"({rates}) and resampled onto the study's grid (dt = {dt:g} s) by linear interpolation")


# ------------------------------------------------------------------------------------------ the model
class RecordedRuns:
    """The reference of recorded runs: run k of the index is the campaign's sample k
    (:class:`bayesval.vehicles.protocol.GivenRuns`).

    ``unladen`` [N]: the abstract model's unladen static load of tractor and semitrailer axles,
    for the added masses of an index without ``m_add1``, ``m_add2``.
    """

    def __init__(self, index: RecordedIndex, channels: dict[str, Channel], unladen: np.ndarray) -> None:
        self.index = index
        self.channels = channels
        self.unladen = np.asarray(unladen, float)
        self.uncertain = frozenset(index.values)

    @property
    def n_runs(self) -> int:
        return self.index.n_runs

    def run_values(self, runs: np.ndarray) -> dict[str, np.ndarray]:
        """The uncertain parameters' values of ``runs`` (row indices of the index)."""
        runs = np.asarray(runs, dtype=np.int64)
        return {k: v[runs] for k, v in self.index.values.items()}

    def nearest_run(self, values: dict[str, float]) -> int:
        """The run whose parameters are nearest to ``values`` (each scaled by its range in the index)."""
        dist = np.zeros(self.n_runs)
        for name, v in self.index.values.items():
            span = float(np.ptp(v)) or 1.0
            dist += ((v - float(values.get(name, np.median(v)))) / span) ** 2
        return int(np.argmin(dist))

    def load(self, runs: np.ndarray, manoeuvre: Manoeuvre, dt: float) -> xr.Dataset:
        """The runs ``runs`` on the manoeuvre's grid of ``dt`` [s], as a (sample, time) Dataset of the
        schema of :mod:`bayesval.vehicles.outputs` with ``m_add1``, ``m_add2`` [kg] and ``source_dt``
        [s] (each run's own median step) per sample. A run with a non-finite value on the grid is
        flagged failed with the channel and time."""
        runs = np.asarray(runs, dtype=np.int64)
        grid = manoeuvre.time_grid(dt)
        tch = self.channels[TIME_KEY]
        keys = [k for k in self.channels if k != TIME_KEY]
        data = {k: np.empty((runs.size, grid.size)) for k in keys}
        source_dt = np.empty(runs.size)
        failed = np.zeros(runs.size, bool)
        reasons = [""] * runs.size
        for i, r in enumerate(runs):
            path = self.index.files[r]
            raw = read_channels(path, self.channels)
            t_main = tch.to_si(raw[TIME_KEY][1])
            check_time(t_main, grid, path, tch)
            source_dt[i] = float(np.median(np.diff(t_main)))
            for k in keys:
                stamps, values = raw[k]
                t = t_main if stamps is None else tch.to_si(stamps)
                if stamps is not None:
                    check_time(t, grid, path, tch)
                if t.size != values.size:
                    raise ParameterError(f"reference.channels.{k}", self.channels[k].name,
                                         f"{values.size} values for {t.size} time stamps", str(path))
                data[k][i] = resample(t, self.channels[k].to_si(values), grid)
            bad = [k for k in keys if not np.isfinite(data[k][i]).all()]
            if bad:
                at = grid[np.argmin(np.isfinite(data[bad[0]][i]))]
                failed[i] = True
                reasons[i] = (f"recorded run {path.name}: channel {self.channels[bad[0]].name!r} "
                              f"({bad[0]}) is not finite at t = {at:.4g} s")
        if "steer" not in data:
            if manoeuvre.closed_loop:   # the steer exists only as what the run's driver did
                raise ParameterError("reference.channels.steer", None, f"manoeuvre {manoeuvre.name!r} is "
                                     "closed-loop: the abstract model takes the steer each recorded run's "
                                     "driver applied, so the runs need a steer channel")
            data["steer"] = np.broadcast_to(manoeuvre.steer(grid), (runs.size, grid.size)).copy()
        ds = make_dataset(grid, data, model="recorded", failed=failed, failure_reason=reasons,
                          attrs={"manoeuvre": manoeuvre.name, "dt": float(dt)})
        m_add = self._m_add(runs, data)
        ds.update({
            "m_add1": ("sample", m_add[:, 0], {"units": "kg"}),
            "m_add2": ("sample", m_add[:, 1], {"units": "kg"}),
            "source_dt": ("sample", source_dt, {"units": "s", "long_name": "the run's own time step"}),
            "run_file": ("sample", np.array([self.index.files[r].name for r in runs], dtype=object)),
        })
        return ds

    def _m_add(self, runs: np.ndarray, data: dict[str, np.ndarray]) -> np.ndarray:
        """(n, 2) added masses [kg]: from the index, else from the recorded static loads (§4.2)."""
        if self.index.m_add is not None:
            return self.index.m_add[runs]
        from bayesval.vehicles.params import G

        fz0 = np.stack([data[f"fz_{a}"][:, 0] for a in AXLES], axis=1)
        return np.stack([(fz0[:, s].sum(axis=1) - self.unladen[u]) / G for u, s in enumerate(UNIT_AXLES)],
                        axis=1)

    def simulate(self, samples: dict[str, np.ndarray], manoeuvre: Manoeuvre, dt: float) -> xr.Dataset:
        """The recorded runs whose parameters equal ``samples`` exactly (recorded runs cannot be
        simulated at other values; an error names the first value no run has)."""
        names = sorted(self.uncertain)
        n = len(next(iter(samples.values()))) if samples else 0
        runs = np.empty(n, np.int64)
        for i in range(n):
            hit = np.ones(self.n_runs, bool)
            for name in names:
                if name in samples:
                    hit &= self.index.values[name] == float(samples[name][i])
            if not hit.any():
                name = next(iter(samples))
                raise ParameterError(f"{name}[{i}]", float(samples[name][i]),
                                     "no recorded run has this value: recorded runs are not simulated at "
                                     "other parameter values", str(self.index.path))
            runs[i] = int(np.argmax(hit))
        return self.load(runs, manoeuvre, dt)


def make_recorded(study) -> RecordedRuns:
    """The recorded-runs reference of ``study`` (index and channel map read and checked)."""
    from bayesval.vehicles.single_track import static_axle_loads

    loads = static_axle_loads(study.abstract_params())[0]
    unladen = np.array([loads[s].sum() for s in UNIT_AXLES])
    return RecordedRuns(study.recorded_index, channel_map(study), unladen)
