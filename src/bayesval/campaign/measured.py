"""Measured runs as the reference (thesis §6.3, "non-parallel data"): a table of metric values measured
on a test track, not paired with simulations.

A study names them with ``[reference] model = "measured"`` and ``runs``, a CSV table relative to the
study file: one row a measured run, one column per metric key of ``[metrics]`` (the measured value, in
the metric's SI unit, e.g. rad/s for a yaw rate), and, optionally, a column per uncertain parameter
with what is known of the run's conditions (e.g. ``payload_fraction``; an empty cell: not known). Other
columns (a run name, a date) are ignored. An empty metric cell is a metric not measured in that run.

The abstract model's runs are not paired with the measured ones: its campaign is the study's usual one
over the uncertain parameters, driven by the open built-in reference model (``[reference] params``
apply to it) at the sampled conditions — the reference supplies the speed profile and the axle loads
the abstract model is driven by (Fig. 4.1), and the manoeuvre its steering. The decision compares the
abstract model's distribution of each metric with the measured runs by the two-sample test
(:mod:`bayesval.hypothesis.two_sample`), in :mod:`bayesval.study.analyse`.

Each metric needs at least :data:`MIN_RUNS` measured values: the Bayesian bootstrap's posterior sd of a
mean is √((n − 1)/(n + 1)) · s/√n, which is below 90 % of the standard error s/√n for fewer than 10
runs — too few runs make the measured group look more certain than it is.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bayesval.errors import ParameterError

#: fewest measured values of a metric (module docstring: the Bayesian bootstrap's sd is ≥ 90 % of s/√n)
MIN_RUNS = 10


@dataclass(frozen=True)
class MeasuredRuns:
    """The measured runs of a study: ``values`` per metric key (NaN where a run did not measure it) and
    ``conditions`` per uncertain parameter given as a column (NaN where not known), one entry a run."""

    path: Path
    values: dict[str, np.ndarray]
    conditions: dict[str, np.ndarray]

    @property
    def n_runs(self) -> int:
        return len(next(iter(self.values.values())))

    def of(self, metric: str) -> np.ndarray:
        """The measured values of ``metric`` (runs that did not measure it left out)."""
        v = self.values[metric]
        return v[np.isfinite(v)]


def _cell(raw: str, column: str, row: int, source: str) -> float:
    """A numeric cell (NaN if empty); text, NaN or ±inf raise naming column and row (the header is
    line 1, so data row r is line r + 1)."""
    raw = raw.strip()
    if raw == "":
        return math.nan
    field = f"{column} (row {row}, line {row + 1})"
    try:
        value = float(raw)
    except ValueError:
        raise ParameterError(field, raw, "not a number", source) from None
    if not math.isfinite(value):
        raise ParameterError(field, raw, "NaN or infinite values are not allowed (leave the cell empty "
                             "for a value not measured)", source)
    return value


def read_measured(path: Path, metrics: tuple[str, ...], conditions: tuple[str, ...]) -> MeasuredRuns:
    """Read and check the measured-runs table ``path``: a column per metric of ``metrics`` (each with at
    least :data:`MIN_RUNS` values), optional columns of ``conditions``; errors name file, column and row."""
    source = str(path)
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise ParameterError("reference.runs", source, f"cannot read the measured runs: {exc.strerror}",
                             source) from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise ParameterError("reference.runs", source, f"not a CSV table: {exc}", source) from None
    if not rows:
        raise ParameterError("reference.runs", source, "the table is empty (a header line is needed)", source)
    header = [h.strip() for h in rows[0]]
    missing = [k for k in metrics if k not in header]
    if missing:
        raise ParameterError(missing[0], None, f"the measured runs have no column {missing[0]!r} (one per "
                             f"metric of the study: {list(metrics)}; the table has {header})", source)
    data = [(i, r) for i, r in enumerate(rows[1:], start=1) if any(c.strip() for c in r)]  # blank: skipped
    cols = {name: header.index(name) for name in (*metrics, *conditions) if name in header}
    table = {name: np.array([_cell(r[j] if j < len(r) else "", name, i, source) for i, r in data],
                            dtype=float) for name, j in cols.items()}
    for key in metrics:
        n = int(np.isfinite(table[key]).sum())
        if n < MIN_RUNS:
            raise ParameterError(key, n, f"only {n} measured run{'s' * (n != 1)} with a value in "
                                 f"{len(data)} rows; at least {MIN_RUNS} are needed for the two-sample test",
                                 source)
    return MeasuredRuns(path, {k: table[k] for k in metrics},
                        {k: table[k] for k in conditions if k in table})
