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

SCHEMA_VERSION = "1.0"


def _section(result) -> dict[str, Any]:
    return result.to_dict() if result is not None else {}


def metric_document(m: MetricRecord) -> dict[str, Any]:
    """One metric's entry of ``results.json``."""
    return {
        "eps": m.eps,
        "data": m.data.to_dict(),
        "likelihood": _section(m.likelihood),
        "parameter_estimation": _section(m.parameter_estimation),
        "model_comparison": _section(m.model_comparison),
        "ppc": _section(m.ppc),
        "included_in_decision": m.included,
        "exclusion_reason": m.exclusion_reason,
        "warnings": m.warnings,
        "eps_scan": _section(m.eps_scan) or None,
        "seconds": m.seconds,
        "inference_data": m.inference_data,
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
            "metrics": {k: {"eps": eps, "label": v.label(k)} for k, eps in v.metrics.items()},
            "config": v.config,
        },
        "run": {**result.metadata, "options": result.options, "wall_seconds": dict(result.timings)},
        "outputs": {"campaign": "campaign", "report": "report.html", "results": "results.json"},
        "test_cases": {
            name: {
                "description": tc.description,
                "overrides": tc.overrides,
                "decision": dict(tc.decision),
                "included_metrics": tc.included_metrics,
                "excluded_metrics": tc.excluded_metrics,
                "metrics": {k: metric_document(m) for k, m in tc.metrics.items()},
            }
            for name, tc in result.test_cases.items()
        },
    }
    return jsonable(doc)


def write_results(result: StudyResult, path: str | Path) -> dict[str, Any]:
    """Build, validate against the schema and write ``results.json``; returns the document."""
    doc = document(result)
    validate_results(doc, source=str(path))
    Path(path).write_text(json.dumps(doc, indent=2, allow_nan=False))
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
