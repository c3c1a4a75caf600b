"""The numbers of a study's results.json that a refactoring must not change, as a small JSON file.

Per test case and metric: the deciding functional's HDI, P(H0 | d), log10 B01 and both decisions;
the thesis's location test (the chosen family, the HDI, P(θ ≤ ε | y) and the decision of parameter
estimation, log10 B01 and the decision of model comparison); and the final decisions.
``tests/data/demo_summary.json`` holds this summary of the packaged thesis study (``bayesval run`` of
``bayesval/studies/thesis_90deg_turn.toml``, the default options; ``bayesval demo`` now calibrates first
and validates another study).

    python scripts/demo_summary.py RESULTS.json [OUT.json]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def summary(doc: dict) -> dict:
    out = {}
    for tc, t in doc["test_cases"].items():
        metrics = {}
        for key, m in t["metrics"].items():
            thesis = m.get("thesis") or m
            pe, mc = thesis["parameter_estimation"], thesis["model_comparison"]
            metrics[key] = {
                "family": m["likelihood"]["family"],
                "hdi": pe["hdi"],
                "p_h0": pe["p_h0"],
                "pe_decision": pe["decision"],
                "log10_bf01": mc["log10_bf01"],
                "mc_decision": mc["decision"],
            }
            if m.get("functionals"):
                f = m["functionals"][0]
                metrics[key]["functional"] = {k: f[k] for k in ("name", "family", "hdi", "p_h0", "log10_bf01",
                                                                "decision_pe", "decision_mc")}
        out[tc] = {"metrics": metrics, "decision": t["decision"], "thesis_decision": t.get("thesis_decision")}
    return out


def main(results: str, out: str = "tests/data/demo_summary.json") -> None:
    doc = json.loads(Path(results).read_text())
    Path(out).write_text(json.dumps(summary(doc), indent=1) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main(*sys.argv[1:])
