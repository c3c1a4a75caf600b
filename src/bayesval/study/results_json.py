"""``results.json``: the machine-readable result of a study, written once, from the records.

The JSON Schema (draft 2020-12) lives beside this module (``results.schema.json``) and is documented
in ``docs/results.md``. Non-finite numbers are written as ``null`` (JSON has no ∞); a Bayes factor too
large for a float is reported through ``log10_bf01``.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

from bayesval.errors import ParameterError
from bayesval.serialize import jsonable
from bayesval.study.records import MetricRecord, StudyResult
from bayesval.study.validity_domain import FIGURE_ONLY

SCHEMA_VERSION = "2.0"


def _section(result) -> dict[str, Any]:
    return result.to_dict() if result is not None else {}


def _category(log10_bf01: float | None) -> str | None:
    from bayesval.hypothesis.evidence import category

    return None if log10_bf01 is None else category(log10_bf01)


def functional_pe(f) -> dict[str, Any]:
    """The parameter estimation of a functional's result: its posterior, HDI against the region of H0."""
    return {"functional": f.name, "family": f.family, "method": f.method, "h0": f.h0, "hdi": list(f.hdi),
            "hdi_prob": f.hdi_prob, "posterior_mean": f.posterior_mean, "p_h0": f.p_h0,
            "p_h0_bound": f.p_h0_bound, "decision": f.decision_pe}


def functional_mc(f) -> dict[str, Any]:
    """The model comparison of a functional's result: P(H0 | d), B01 where a proper prior defines it, κ."""
    from bayesval.hypothesis.evidence import bf01_float

    return {"functional": f.name, "family": f.family, "method": f.method, "h0": f.h0, "p_h0": f.p_h0,
            "log10_bf01": f.log10_bf01, "log10_bf01_reason": f.log10_bf01_reason,
            "log10_bf01_error": f.log10_bf01_error,
            "bf01": None if f.log10_bf01 is None else bf01_float(f.log10_bf01),
            "confidence": f.kappa, "category": _category(f.log10_bf01), "decision": f.decision_mc,
            "prior_h0": f.prior_h0, "threshold": f.threshold}


def _with_functional(section: dict[str, Any]) -> dict[str, Any]:
    return {"functional": "location", **section} if section else {}


def thesis_document(m: MetricRecord) -> dict[str, Any]:
    """The thesis's test on θ_l of one metric, whether or not it decides."""
    t = m.thesis
    if t is None:
        return {}
    return {"family": t.family, "priors": t.priors, "decides": m.rule == "thesis",
            "included_in_decision": t.included, "exclusion_reason": t.exclusion_reason,
            "parameter_estimation": _with_functional(_section(t.parameter_estimation)),
            "model_comparison": _with_functional(_section(t.model_comparison)),
            "eps_scan": _section(t.eps_scan) or None, "location_doc": t.location_doc,
            "prior_deviations": list(t.prior_deviations),
            "prior_sensitivity": t.prior_sensitivity.to_dict() if t.prior_sensitivity is not None else None}


def metric_document(m: MetricRecord) -> dict[str, Any]:
    """One metric's entry of ``results.json``: ``parameter_estimation`` and ``model_comparison`` are
    the deciding result's (the functional's, or the thesis's where ``rule`` is "thesis"), ``thesis``
    the test on θ_l either way, ``functionals`` every functional result computed, ``guard`` the
    samples' own word; on measured runs ``measured`` the two groups (:class:`MeasuredGroup`)."""
    thesis = thesis_document(m)
    if m.rule == "thesis":
        pe, mc = thesis.get("parameter_estimation", {}), thesis.get("model_comparison", {})
    elif m.decisive is not None:
        pe, mc = functional_pe(m.decisive), functional_mc(m.decisive)
    else:
        pe, mc = {}, {}
    return {
        "eps": m.eps,
        "functional": m.functional,
        "rule": m.rule,
        "decision": {"parameter_estimation": m.decision("parameter_estimation"),
                     "model_comparison": m.decision("model_comparison")},
        "data": m.data.to_dict(),
        "guard": _section(m.guard) or None,
        "parameter_estimation": pe,
        "model_comparison": mc,
        "functionals": [f.to_dict() for f in ([m.decisive] if m.decisive else []) + m.beside],
        "thesis": thesis,
        "likelihood": _section(m.likelihood),
        "ppc": _section(m.ppc),
        "included_in_decision": m.included,
        "exclusion_reason": m.exclusion_reason,
        "warnings": [n.to_dict() for n in m.warnings],
        "eps_scan": _section(m.eps_scan) or None,
        "seconds": m.seconds,
        "inference_data": m.inference_data,
        **({"measured": m.measured.to_dict()} if m.measured is not None else {}),
        **({"abstract_failures": m.abstract_failures.to_dict()} if m.abstract_failures is not None else {}),
    }


def document(result: StudyResult) -> dict[str, Any]:
    """The ``results.json`` document of a study result."""
    v = result.info
    doc = {
        "schema_version": SCHEMA_VERSION,
        "study": {
            "name": v.name,
            "source": v.source,
            "config_hash": v.config_hash,
            "seed": v.seed,
            "samples": int(result.metadata.get("samples", 0)),
            "manoeuvre": v.manoeuvre,
            "uncertain": v.uncertain,
            "abstract_params": v.abstract_params,
            "abstract_param_units": v.abstract_param_units,
            "metrics": {k: {"eps": eps, "label": v.label(k), "functional": v.metric_functionals.get(k)}
                        for k, eps in v.metrics.items()},
            "config": v.config,
        },
        "run": {**result.metadata, "options": result.options, "wall_seconds": dict(result.timings)},
        "campaign": {"outside_validity": result.outside_validity,
                     "outside_validity_handling": result.outside_validity_handling,
                     "resampled": result.resampled or None},
        "calibration": result.calibration.to_dict() if result.calibration is not None else None,
        "outputs": {"campaign": "campaign", "report": "report.html", "results": "results.json",
                    **({"calibration": result.calibration.output}
                       if result.calibration is not None and result.calibration.output else {})},
        "test_cases": {
            name: {
                "description": tc.description,
                "overrides": tc.overrides,
                "decision": dict(tc.decision),
                "thesis_decision": dict(tc.thesis_decision),
                **({"manoeuvre_decision": {k: dict(v) for k, v in tc.manoeuvre_decision.items()}}
                   if tc.manoeuvre_decision else {}),
                "verdict": tc.verdict,
                "included_metrics": tc.included_metrics,
                "excluded_metrics": tc.excluded_metrics,
                "joint": tc.joint.to_dict() if tc.joint is not None else None,
                "joint_reason": tc.joint_reason,
                "metrics": {k: metric_document(m) for k, m in tc.metrics.items()},
                **({"validity_domain": {k: {f: v for f, v in dom.items() if f not in FIGURE_ONLY}
                                        for k, dom in tc.validity_domain.items()}}
                   if tc.validity_domain is not None else {}),
            }
            for name, tc in result.test_cases.items()
        },
    }
    return jsonable(doc)


def write_results(result: StudyResult, path: str | Path) -> dict[str, Any]:
    """Build, validate against the schema and write ``results.json``; returns the document."""
    doc = document(result)
    text = json.dumps(doc, indent=2, allow_nan=False)
    try:
        validate_results(doc, source=str(path))
    except ParameterError as exc:  # nothing computed is lost: the document is kept beside, and named
        kept = Path(path).with_suffix(".invalid.json")
        kept.write_text(text)
        exc.add_note(f"the results were written to {kept}")
        raise
    Path(path).write_text(text)
    return doc


def load_schema() -> dict[str, Any]:
    """The JSON Schema of ``results.json`` (draft 2020-12)."""
    return json.loads(resources.files("bayesval.study").joinpath("results.schema.json").read_text())


def validate_results(doc: dict[str, Any], source: str | None = None) -> None:
    """Raise :class:`ParameterError` naming the JSON path of the first schema violation."""
    import jsonschema

    validator = jsonschema.Draft202012Validator(load_schema())
    errors = sorted(validator.iter_errors(doc), key=lambda e: list(e.absolute_path))
    if errors:
        e = errors[0]
        where = "/".join(str(p) for p in e.absolute_path) or "(root)"
        value = e.instance if not isinstance(e.instance, dict | list) else type(e.instance).__name__
        raise ParameterError(where, value, e.message, source)


def load_results(path: str | Path) -> dict[str, Any]:
    """Read and validate a ``results.json``."""
    doc = json.loads(Path(path).read_text())
    validate_results(doc, source=str(path))
    return doc
