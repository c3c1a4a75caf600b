"""One chunk of a campaign: reference first, then every test case's abstract model (thesis §4.2, §5.2.1).

For a batch of samples of the uncertain parameters the reference model runs once; its speed profile,
axle loads and added masses (:meth:`DriveInputs.from_run`) drive the abstract model of every test case;
the metrics of both give x_I, x_A and d_x = |x_A − x_I| / |x_I| (Eq. 4.1) per sample, test case and
metric; samples whose reference run left its model's validity envelope are flagged in d
(:func:`~bayesval.campaign.differences.mark_outside_validity`). Uncertain parameters go to the model(s)
that know them: names in the reference's
``uncertain`` set to the reference, names the abstract model takes (:class:`AbstractParams` fields
for the built-in one, its ``uncertain`` set for a user class, :mod:`.abstract`) to the abstract model
(both, for a name in both: "same values for both models", §4.2).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np
import xarray as xr

from bayesval.campaign.abstract import abstract_models_for, abstract_uncertain, checked_run, is_builtin
from bayesval.campaign.config import Study, StudyConfigError
from bayesval.campaign.differences import mark_outside_validity, relative_difference
from bayesval.campaign.plugins import reference_for
from bayesval.campaign.sampling import draw_samples
from bayesval.errors import ParameterError, SimulationError
from bayesval.vehicles.inputs import DriveInputs
from bayesval.vehicles.protocol import GivenRuns

#: variable names of a chunk Dataset that an uncertain parameter may not take.
RESERVED = frozenset(
    {
        "x_I",
        "x_A",
        "d",
        "flags",
        "failed_reference",
        "failure_reason_reference",
        "failed_abstract",
        "failure_reason_abstract",
        "validity_reference",
        "validity_time_reference",
        "validity_reason_reference",
        "m_add1",
        "m_add2",
        "source_dt_reference",
    }
)


@dataclass
class ChunkResult:
    """``results``: (sample, test_case, metric) Dataset; ``timeseries``: model name → (sample, time)
    Dataset for the samples whose full time series are kept ("reference" and one per test case)."""

    results: xr.Dataset
    timeseries: dict[str, xr.Dataset] = field(default_factory=dict)


def split_uncertain(study: Study, reference_names: frozenset[str]) -> tuple[list[str], list[str]]:
    """(names for the reference, names for the abstract model); an uncertain parameter neither model
    knows, or a reserved name, raises :class:`StudyConfigError` at its line."""
    to_ref, to_abs = [], []
    abstract_names = abstract_uncertain(study)
    for name in study.spec.uncertain:
        if name in RESERVED:
            raise study.error(("uncertain", name), name, f"reserved name; avoid {sorted(RESERVED)}")
        known = False
        if name in reference_names:
            to_ref.append(name)
            known = True
        if name in abstract_names:
            to_abs.append(name)
            known = True
        if not known:
            which = "fields" if is_builtin(study) else "uncertain"
            raise study.error(
                ("uncertain", name),
                name,
                f"neither the reference model (uncertain: {sorted(reference_names)}) nor the "
                f"abstract model ({which}: {sorted(abstract_names)}) has this parameter",
            )
    return to_ref, to_abs


#: a model's name for a per-sample parameter value: ``NAME`` or ``NAME[i]`` (i: index in the batch)
_SAMPLE_FIELD = re.compile(r"(?P<name>[A-Za-z_][A-Za-z0-9_]*)(?:\[(?P<i>\d+)\])?")


def sampled_value_error(study: Study, exc: ParameterError, names: list[str], labels: np.ndarray,
                        model: str) -> StudyConfigError | None:
    """A model's refusal of a value drawn for an uncertain parameter, as an error at the study key it
    was drawn from (``uncertain.NAME``, or ``timeseries.nominal.NAME`` for the nominal run), naming
    the sample, its value, the model's reason and the values the distribution draws; ``None`` if
    ``exc`` is about something else. ``labels`` are the global sample indices of the batch."""
    m = _SAMPLE_FIELD.fullmatch(str(exc.field))
    if m is None or m["name"] not in names:
        return None
    name = m["name"]
    dist = study.spec.uncertain[name]
    label = int(labels[int(m["i"])]) if m["i"] is not None and int(m["i"]) < labels.size else None
    value = exc.value if np.ndim(exc.value) == 0 else None
    drawn = f" = {value:.6g}" if isinstance(value, int | float | np.number) else ""
    if label is not None and label < 0 and name in study.spec.timeseries.nominal:
        return study.error(("timeseries", "nominal", name), study.spec.timeseries.nominal[name],
                           f"the {model} refuses the nominal run's value: {exc.reason}")
    which = "the nominal run's value (the median)" if label is not None and label < 0 else (
        f"sample {label}{drawn}" if label is not None else f"a sampled value{drawn}")
    lo, hi = (float(x) for x in dist.frozen().support())
    return study.error(("uncertain", name), str(dist),
                       f"the {model} refuses {which}: {exc.reason}; this distribution draws values in "
                       f"[{lo:g}, {hi:g}]")


def sample_values(study: Study, labels: np.ndarray, names: list[str] | None = None) -> dict[str, np.ndarray]:
    """The uncertain parameters' values (``names``, default all) of the samples ``labels``: drawn
    (:func:`~bayesval.campaign.sampling.draw_samples`), or those of the runs when the reference's
    runs are given (recorded runs: sample k is run k)."""
    ref = reference_for(study)
    names = list(study.spec.uncertain) if names is None else names
    if isinstance(ref, GivenRuns):
        values = ref.run_values(labels)
        return {k: values[k] for k in names}
    return draw_samples({k: study.spec.uncertain[k] for k in names}, labels, study.spec.seed)


def check_study(study: Study) -> None:
    """Fail early, in the calling process, on what can only be checked with the models at hand."""
    ref = reference_for(study)
    split_uncertain(study, frozenset(ref.uncertain))


def _metrics(run: xr.Dataset, study: Study, which: str, man, metric_keys: tuple[str, ...]) -> xr.DataArray:
    """The metrics ``metric_keys`` of a run of ``man`` as a (sample, metric) DataArray (units in
    ``attrs['units']``)."""
    from bayesval.metrics import EXTRA_KEYS, METRIC_KEYS, compute_metrics, missing_variables

    for key, needs in missing_variables(metric_keys, run.data_vars).items():
        raise study.error(("metrics", key), key, f"needs the run variable(s) {list(needs)}, which the "
                          f"{which} model's runs do not have")
    m = compute_metrics(run, man, keys=metric_keys, outline=study.outline)  # only what the study uses
    missing = [k for k in metric_keys if k not in m]
    if missing:
        raise study.error(
            ("metrics", missing[0]),
            missing[0],
            f"compute_metrics does not provide it (has {sorted((*METRIC_KEYS, *EXTRA_KEYS))})",
        )
    keys = list(metric_keys)
    # stacked in numpy: xr.concat over the metrics costs more than computing them
    values = np.stack([np.asarray(m[k].values, dtype=float) for k in keys], axis=1)
    return xr.DataArray(
        values,
        dims=("sample", "metric"),
        coords={"sample": m["sample"].values, "metric": keys},
        name=keys[0],  # as xr.concat named it
        attrs={
            "long_name": f"metrics of the {which} model",
            "units": ", ".join(f"{k}: {m[k].attrs.get('units', '')}" for k in keys),
        },
    )


def _usable(inputs: DriveInputs) -> np.ndarray:
    """Samples whose reference inputs can drive the abstract model (finite, speed > 0)."""
    return (
        np.isfinite(inputs.vx).all(axis=1)
        & (inputs.vx > 0).all(axis=1)
        & np.isfinite(inputs.fz).all(axis=(1, 2))
        & np.isfinite(inputs.m_add).all(axis=1)
    )


def _validity(ref_run: xr.Dataset, n: int) -> dict[str, tuple]:
    """The reference run's validity per sample (``validity``, ``validity_time``, ``validity_reason``
    with the bits of :mod:`bayesval.vehicles.reference.validity`), as the chunk's ``*_reference``
    variables; a reference model without them counts as inside its envelope."""
    if "validity" not in ref_run:
        flags, attrs, time, reason = np.zeros(n, np.int8), {}, np.full(n, np.nan), np.full(n, "", dtype=str)
    else:
        flags, attrs = np.asarray(ref_run["validity"].values, np.int8), ref_run["validity"].attrs
        time = np.asarray(ref_run["validity_time"].values, float)
        reason = np.asarray(ref_run["validity_reason"].values, object).astype(str)
    return {
        "validity_reference": ("sample", flags, attrs),
        "validity_time_reference": ("sample", time, {"units": "s"}),
        "validity_reason_reference": ("sample", reason),
    }


def resolved_manoeuvre(study: Study, prefix: str, man):
    """``man`` with a ``target_ay`` amplitude set on the reference's nominal run (ISO 14791: the steer
    amplitude is set by the first unit's peak lateral acceleration), the same for every sample and
    both models; computed once per study object."""
    from bayesval.manoeuvres import resolve_target

    if not getattr(man, "needs_resolution", False):
        return man
    cache = study.__dict__.setdefault("_resolved_manoeuvres", {})
    if prefix not in cache:
        ref = reference_for(study)
        if isinstance(ref, GivenRuns):
            raise study.error(("manoeuvres",) if study.spec.manoeuvres else ("manoeuvre",), man.name,
                              "target_ay needs a simulated reference to set the amplitude; give amplitude")
        to_ref, _ = split_uncertain(study, frozenset(ref.uncertain))
        nominal = {k: np.array([v]) for k, v in study.nominal_values().items() if k in to_ref}

        def peak(m) -> float:
            return float(np.max(np.abs(ref.simulate(nominal, m, study.spec.dt)["ay1"].values)))

        cache[prefix] = resolve_target(man, peak)
    return cache[prefix]


def simulate_batch(
    study: Study, samples: dict[str, np.ndarray], labels: np.ndarray, keep: np.ndarray | None = None,
    runs: np.ndarray | None = None,
) -> ChunkResult:
    """Run the reference and every test case for the parameter ``samples`` (arrays of equal length)
    labelled by the global sample indices ``labels``; keep full time series where ``keep`` is True.
    A reference of given runs (:class:`GivenRuns`) loads ``runs`` (default: ``labels``) instead.

    Every manoeuvre of the study runs with the same samples; in a multi-manoeuvre study its metrics
    are named ``<label>/<metric>`` and the per-sample flags combine all manoeuvres (failed: in any;
    reasons: each prefixed by its manoeuvre); time series are kept for the first manoeuvre only (their
    time grids differ)."""
    parts = [(prefix, _simulate_manoeuvre(study, resolved_manoeuvre(study, prefix, man), keys, samples,
                                          labels, keep if i == 0 else None, runs))
             for i, (prefix, man, keys) in enumerate(study.manoeuvre_runs)]
    if len(parts) == 1 and parts[0][0] == "":
        return parts[0][1]
    return _combine(parts)


def _combine(parts: list[tuple[str, ChunkResult]]) -> ChunkResult:
    """One chunk of several manoeuvres: metrics side by side as ``<label>/<metric>``, flags combined."""
    blocks = []
    for prefix, part in parts:
        r = part.results
        blocks.append(r[["x_I", "x_A", "d", "flags"]].assign_coords(
            metric=[prefix + str(k) for k in r["metric"].values]))
    ds = xr.concat(blocks, dim="metric", data_vars="all", coords="minimal", compat="override",
                   join="override")
    first = parts[0][1].results
    for name in first.data_vars:
        if name in ("x_I", "x_A", "d", "flags"):
            continue
        if "metric" in first[name].dims:
            continue
        ds[name] = first[name]
    def joined(var: str) -> np.ndarray:
        out = np.asarray(first[var].values, dtype=object).astype(str).copy()
        out[:] = ""
        for prefix, part in parts:
            v = np.asarray(part.results[var].values, dtype=object).astype(str)
            tagged = np.where(v != "", np.char.add(prefix.rstrip("/") + ": ", v.astype(str)), "")
            out = np.where((out != "") & (tagged != ""), np.char.add(np.char.add(out, "; "), tagged),
                           np.where(out != "", out, tagged))
        return out

    for flag, reason in (("failed_reference", "failure_reason_reference"),
                         ("failed_abstract", "failure_reason_abstract")):
        ds[flag] = (first[flag].dims, np.logical_or.reduce([np.asarray(p.results[flag].values, bool)
                                                             for _, p in parts]))
        ds[reason] = (first[reason].dims, joined(reason))
    ds["validity_reference"] = ("sample", np.bitwise_or.reduce(
        [np.asarray(p.results["validity_reference"].values, np.int8) for _, p in parts]),
        first["validity_reference"].attrs)
    ds["validity_time_reference"] = ("sample", np.fmin.reduce(
        [np.asarray(p.results["validity_time_reference"].values, float) for _, p in parts]), {"units": "s"})
    ds["validity_reason_reference"] = ("sample", joined("validity_reason_reference"))
    return ChunkResult(ds, parts[0][1].timeseries)


def _simulate_manoeuvre(
    study: Study, man, metric_keys: tuple[str, ...], samples: dict[str, np.ndarray], labels: np.ndarray,
    keep: np.ndarray | None = None, runs: np.ndarray | None = None,
) -> ChunkResult:
    """:func:`simulate_batch` for one manoeuvre ``man`` and its ``metric_keys``."""
    labels = np.asarray(labels, dtype=np.int64)
    n = labels.size
    ref = reference_for(study)
    to_ref, to_abs = split_uncertain(study, frozenset(ref.uncertain))
    dt = study.spec.dt

    try:
        if isinstance(ref, GivenRuns):
            ref_run = ref.load(labels if runs is None else np.asarray(runs, np.int64), man, dt)
        else:
            ref_run = ref.simulate({k: np.asarray(samples[k], float) for k in to_ref}, man, dt)
    except ParameterError as exc:
        raise (sampled_value_error(study, exc, to_ref, labels, "reference model") or exc) from None
    if ref_run.sizes.get("sample") != n:
        raise SimulationError(f"reference model returned {ref_run.sizes.get('sample')} samples for {n}")
    ref_run = ref_run.assign_coords(sample=labels)
    x_i = _metrics(ref_run, study, "reference", man, metric_keys)
    inputs = DriveInputs.from_run(ref_run, closed_loop=man.closed_loop)
    per_sample = {k: np.asarray(samples[k], float) for k in to_abs} or None

    # a diverged reference sample has NaN inputs after its failure: its abstract runs are skipped,
    # flagged and given NaN metrics, so that the other samples of the batch complete
    usable = _usable(inputs)
    if not usable.all():
        inputs = inputs.subset(usable)
        per_sample = {k: v[usable] for k, v in per_sample.items()} if per_sample else None
    skipped = "not simulated: the reference run of this sample failed or gave non-finite inputs"

    x_a, failed_a, reason_a, abs_runs = [], [], [], {}
    for name, model in abstract_models_for(study).items():
        if usable.any():
            mine = {k: v for k, v in (per_sample or {}).items() if k in model.uncertain}
            try:
                run = checked_run(model.simulate(mine, man, dt, inputs), int(usable.sum()), study, name)
            except ParameterError as exc:
                bad = sampled_value_error(study, exc, to_abs, labels[usable], f"abstract model ({name})")
                raise (bad or exc) from None
            run = run.assign_coords(sample=labels[usable])
            metrics = _metrics(run, study, f"abstract ({name})", man, metric_keys)
            failed = np.asarray(run["failed"].values, bool)
            reason = np.asarray(run["failure_reason"].values, dtype=object).astype(str)
        else:
            run, metrics, failed, reason = None, None, np.zeros(0, bool), np.zeros(0, dtype=str)
        if usable.all():
            x_a.append(metrics)
            failed_a.append(failed)
            reason_a.append(reason)
        else:
            full = xr.DataArray(
                np.full((n, len(metric_keys)), np.nan),
                dims=("sample", "metric"),
                coords={"sample": labels, "metric": list(metric_keys)},
            )
            if metrics is not None:
                full.loc[{"sample": labels[usable]}] = metrics.values
            x_a.append(full)
            f = np.ones(n, bool)
            f[usable] = failed
            r = np.full(n, skipped, dtype=object)
            r[usable] = reason
            failed_a.append(f)
            reason_a.append(r.astype(str))
            if run is not None:
                run = run.reindex(sample=labels, fill_value={"failed": True, "failure_reason": skipped})
        if keep is not None and keep.any() and run is not None:
            abs_runs[name] = run.isel(sample=np.flatnonzero(keep))
    tcs = list(study.test_case_names)
    x_a = (
        xr.concat(x_a, dim="test_case")
        .assign_coords(test_case=tcs)
        .transpose("sample", "test_case", "metric")
    )
    x_a.attrs["long_name"] = "metrics of the abstract model, per test case"
    diff_spec = study.spec.differences
    d, flags = relative_difference(
        x_a, x_i, zero_tolerance=diff_spec.zero_tolerance, on_zero=diff_spec.on_zero
    )
    validity = _validity(ref_run, n)
    flags = mark_outside_validity(flags, validity["validity_reference"][1] != 0,
                                  keep=diff_spec.outside_validity == "keep")

    ds = xr.Dataset({"x_I": x_i, "x_A": x_a, "d": d, "flags": flags})
    for name, values in samples.items():
        ds[name] = ("sample", np.asarray(values, float), {"long_name": f"sampled uncertain parameter {name}"})
    ds["failed_reference"] = ("sample", np.asarray(ref_run["failed"].values, bool))
    ds["failure_reason_reference"] = (
        "sample",
        np.asarray(ref_run["failure_reason"].values, object).astype(str),
    )
    ds.update(validity)
    ds["failed_abstract"] = (("sample", "test_case"), np.stack(failed_a, axis=1))
    ds["failure_reason_abstract"] = (("sample", "test_case"), np.stack(reason_a, axis=1))
    for k in ("m_add1", "m_add2"):
        if k in ref_run:
            ds[k] = (
                "sample",
                np.asarray(ref_run[k].values, float),
                {"units": "kg", "long_name": f"added mass {k} (§4.2)"},
            )
    if "source_dt" in ref_run:  # recorded runs: each run's own step, to tell which were resampled
        ds["source_dt_reference"] = ("sample", np.asarray(ref_run["source_dt"].values, float),
                                     {"units": "s", "long_name": "time step of the recorded reference run"})
    ds = ds.assign_coords(sample=labels, test_case=tcs, metric=list(metric_keys))

    timeseries = {}
    if keep is not None and keep.any():
        timeseries = {"reference": ref_run.isel(sample=np.flatnonzero(keep)), **abs_runs}
    return ChunkResult(ds, timeseries)


def run_chunk(study: Study, start: int, stop: int, keep_timeseries: np.ndarray | None = None) -> ChunkResult:
    """Samples ``start`` … ``stop − 1`` of the study (drawn by sample index, :mod:`.sampling`);
    ``keep_timeseries`` lists the global indices in this range whose time series are kept."""
    if not 0 <= start < stop <= study.n_samples:
        raise ParameterError("chunk", (start, stop), f"must satisfy 0 <= start < stop <= {study.n_samples}")
    labels = np.arange(start, stop)
    samples = sample_values(study, labels)
    keep = np.isin(labels, np.asarray(keep_timeseries if keep_timeseries is not None else [], dtype=np.int64))
    return simulate_batch(study, samples, labels, keep)


def run_nominal(study: Study) -> ChunkResult:
    """The deterministic nominal run outside the Monte Carlo sample (uncertain parameters at
    ``[timeseries] nominal`` values, e.g. p = 0 as in Figs. 5.3–5.5), labelled sample −1."""
    values = study.nominal_values()
    ref = reference_for(study)
    if isinstance(ref, GivenRuns):  # the run nearest to the nominal values stands for them
        run = np.array([ref.nearest_run(values)])
        return simulate_batch(study, ref.run_values(run), np.array([-1]), keep=np.array([True]), runs=run)
    res = simulate_batch(
        study, {k: np.array([v]) for k, v in values.items()}, np.array([-1]), keep=np.array([True])
    )
    return res
