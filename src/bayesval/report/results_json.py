"""``results.json``: the machine-readable result of a study, and its JSON Schema.

The schema lives beside this module (``results.schema.json``) and is documented in
``docs/results.md``. Non-finite numbers are written as ``null`` (JSON has no ∞); a Bayes factor
too large for a float is reported through ``log10_bf01``.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

from bayesval.errors import ParameterError

if TYPE_CHECKING:
    from bayesval.study import StudyResult

SCHEMA_VERSION = "1.0"


def build_results(result: StudyResult) -> dict[str, Any]:
    """The ``results.json`` document of a study result."""
    from bayesval.study import jsonable
    from bayesval.vehicles.params import UNITS

    v = result.study
    doc = {
        "schema_version": SCHEMA_VERSION,
        "study": {
            "name": v.name,
            "source": v.source,
            "config_hash": v.config_hash,
            "seed": v.seed,
            "samples": int(result.campaign.sizes.get("sample", 0)),
            "manoeuvre": v.manoeuvre,
            "uncertain": v.uncertain,
            "abstract_params": v.abstract_params,
            "abstract_param_units": {k: UNITS.get(k, "") for k in v.abstract_params},
            "metrics": {
                k: {"eps": eps, "label": v.metric_labels.get(k) or k} for k, eps in v.metrics.items()
            },
            "config": v.config,
        },
        "run": {**result.metadata, "options": result.options, "wall_seconds": dict(result.timings)},
        "outputs": {"campaign": "campaign", "report": "report.html", "results": "results.json"},
        "test_cases": {},
    }
    for tc, per_metric in result.analyses.items():
        excluded = {k: m.exclusion_reason for k, m in per_metric.items() if not m.included_in_decision}
        doc["test_cases"][tc] = {
            "description": v.test_case_descriptions.get(tc, ""),
            "overrides": v.test_cases.get(tc, {}),
            "decision": dict(result.decisions[tc]),
            "included_metrics": [k for k, m in per_metric.items() if m.included_in_decision],
            "excluded_metrics": excluded,
            "metrics": {k: m.to_dict() for k, m in per_metric.items()},
        }
    return jsonable(doc)


def write_results(result: StudyResult, path: str | Path) -> dict[str, Any]:
    """Build, validate against the schema and write ``results.json``; returns the document."""
    doc = build_results(result)
    validate_results(doc, source=str(path))
    Path(path).write_text(json.dumps(doc, indent=2, allow_nan=False))
    return doc


def load_schema() -> dict[str, Any]:
    """The JSON Schema of ``results.json`` (draft 2020-12)."""
    text = resources.files("bayesval.report").joinpath("results.schema.json").read_text()
    return json.loads(text)


def validate_results(doc: dict[str, Any], source: str | None = None) -> None:
    """Raise :class:`ParameterError` naming the JSON path of the first schema violation."""
    import jsonschema

    validator = jsonschema.Draft202012Validator(load_schema())
    errors = sorted(validator.iter_errors(doc), key=lambda e: list(e.absolute_path))
    if errors:
        e = errors[0]
        where = "/".join(str(p) for p in e.absolute_path) or "(root)"
        raise ParameterError(
            where,
            e.instance if not isinstance(e.instance, dict | list) else type(e.instance).__name__,
            e.message,
            source,
        )


def load_results(path: str | Path) -> dict[str, Any]:
    """Read and validate a ``results.json``."""
    doc = json.loads(Path(path).read_text())
    validate_results(doc, source=str(path))
    return doc
