# ruff: noqa: E501  (transcribed tables and Markdown rows)
"""Write the generated part of ``docs/thesis-comparison.md`` from a ``results.json`` of the default study.

Usage: ``bayesval demo --thesis --out runs/thesis`` (the thesis's rule: its priors, the best
non-degenerate family by SSE, the test on θ_l), then
``python scripts/thesis_comparison.py runs/thesis/results.json [docs/thesis-comparison.md]``.
Everything from the heading ``## Reading the differences`` on is hand-written and kept as it is.
The thesis's numbers below are transcribed from its Tables 5.3-5.15.
"""

import json
import sys
from pathlib import Path

from bayesval.hypothesis.decisions import final_decision

READING = "## Reading the differences"
doc = json.loads(Path(sys.argv[1]).read_text())
target = Path(sys.argv[2] if len(sys.argv) > 2 else "docs/thesis-comparison.md")
KEYS = [
    "peak_yaw_rate_tractor",
    "peak_yaw_rate_trailer",
    "peak_lat_acc_tractor",
    "peak_lat_acc_trailer",
    "rearward_amplification",
    "rise_time_lat_acc_tractor",
    "rise_time_lat_acc_trailer",
    "peak_low_speed_offtracking",
]
SYM = ["M_p,ψ̇1", "M_p,ψ̇2", "M_p,ay1", "M_p,ay2", "RWA_ay", "t_r,ay1", "t_r,ay2", "M_p,LSOT"]
TH = {
    "TC1": dict(
        fam=["beta"] * 4 + ["laplace_asymmetric"] * 2 + ["beta"] * 2,
        p=[0.44, 0.44, 0.57, 0.43, 0.15, 0.40, 0.51, 0.45],
        pe=["valid"] * 8,
        mc=["valid"] * 8,
        bf=["∞"] * 8,
        final=("accepted", "accepted"),
        tables="5.3, 5.5, 5.6, 5.7",
    ),
    "TC2": dict(
        fam=["pareto", "pareto", "beta", "pareto", "laplace_asymmetric", "skewnorm", "triang", "t"],
        p=[0.80, 0.80, 0.61, 0.84, 0.12, 0.22, 1.00, 0.00],
        pe=["invalid"] * 4 + ["valid", "inconclusive", "valid", "valid"],
        mc=["invalid"] * 4 + ["valid"] * 4,
        bf=["0"] * 4 + ["∞"] * 4,
        final=("rejected", "rejected"),
        tables="5.8, 5.9, 5.10, 5.11",
    ),
    "TC3": dict(
        fam=["beta"] * 4 + ["laplace_asymmetric"] * 2 + ["skewnorm", "beta"],
        p=[0.49, 0.52, 0.52, 0.49, 0.15, 0.31, 0.53, 0.48],
        pe=["invalid"] * 4 + ["valid", "valid", "invalid", "invalid"],
        mc=["invalid"] * 4 + ["valid", "valid", "invalid", "invalid"],
        bf=["0"] * 4 + ["∞", "∞", "0", "0"],
        final=("rejected", "rejected"),
        tables="5.12, 5.13, 5.14, 5.15",
    ),
}


def f(x, n=3):
    return "–" if x is None else (f"{x:.{n}g}" if isinstance(x, float) else str(x))


out = []
w = out.append
s = doc["study"]
run = doc["run"]
w("# Comparison with the thesis (default study)\n")
w(
    f"Study `{s['name']}`: {s['samples']} samples, seed {s['seed']}, config SHA-256 `{s['config_hash'][:16]}…`, "
    f"bayesval {run['versions']['bayesval']}; run with `bayesval demo` on {run.get('started', '')[:10]}. "
    f"Wall time: campaign {run['wall_seconds'].get('campaign', 0):.0f} s, analysis {run['wall_seconds'].get('analysis', 0):.0f} s, "
    f"report {run['wall_seconds'].get('report', 0):.0f} s, total {run['wall_seconds'].get('total', 0):.0f} s.\n"
)
w(
    "The thesis's numbers are from its Tables 5.3–5.15; ours from `results.json` of that run, made with "
    "`bayesval demo --thesis`: the thesis's rule — the best-ranked family by SSE whose fit is not degenerate, the "
    "thesis's priors (Eq. 5.2, 5.3), the test on the location parameter θ_l — with a finite log10 B01 where the "
    "thesis reported ∞ or 0. The reference model here is the open implementation model of this project, not the "
    "thesis's proprietary one, so the relative differences — and with them the likelihood families, p-values and "
    "per-metric decisions — follow from our physics; where they differ from the thesis we keep the physics and "
    "report the difference. Decisions: PE = parameter estimation (95 % HDI vs ROPE [0, ε]), MC = model comparison "
    "(κ ≥ 90 %). Metrics whose PPC flags a biased statistical model are excluded from our final decision (§5.3.2.2); "
    "the thesis kept them in its final tables. The last columns give the default decision of bayesval beside it: "
    "H0: P(d ≤ ε) ≥ 0.95, family-free (docs/hypotheses.md).\n"
)
w("## Final decisions\n")
w("| test case | thesis PE | ours PE | thesis MC | ours MC | metrics excluded (ours) | coverage PE / MC (default) |")
w("| --- | --- | --- | --- | --- | --- | --- |")
for tc, th in TH.items():
    t = doc["test_cases"].get(tc)
    if not t:
        continue
    cov = [m["functionals"][0] for m in t["metrics"].values() if m.get("functionals")]
    w(
        f"| {tc} | {th['final'][0]} | **{t['thesis_decision']['parameter_estimation']}** | {th['final'][1]} | "
        f"**{t['thesis_decision']['model_comparison']}** | {', '.join(t['excluded_metrics']) or 'none'} | "
        f"{final_decision(f['decision_pe'] for f in cov)} / {final_decision(f['decision_mc'] for f in cov)} |"
    )
w("")
for tc, th in TH.items():
    t = doc["test_cases"].get(tc)
    if not t:
        continue
    w(f"## {tc} ({t.get('description', '')}; thesis Tables {th['tables']})\n")
    w(
        "| metric | ε | mean d (ours) | d ≤ ε (ours) | likelihood thesis | ours | p-value (mean) thesis | ours | PE thesis | PE ours (HDI) | MC thesis B01 | ours log10 B01 | MC thesis | MC ours | in decision | coverage PE / MC |"
    )
    w("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for i, k in enumerate(KEYS):
        m = t["metrics"].get(k)
        if m is None:
            continue
        pe, mc, ppc = m["thesis"]["parameter_estimation"], m["thesis"]["model_comparison"], m["ppc"]
        hdi = pe.get("hdi") or [None, None]
        pm = (ppc.get("p_values") or {}).get("mean")
        cov = (m.get("functionals") or [{}])[0]
        share = m["guard"]["share_within_eps"] if m.get("guard") else None
        w(
            f"| {SYM[i]} | {100 * m['eps']:g} % | {f(m['data']['mean'])} | {'–' if share is None else f'{100 * share:.1f} %'} | "
            f"{th['fam'][i]} | {m['likelihood'].get('family', '–')} | "
            f"{th['p'][i]:.2f} | {f(pm, 2)} | {th['pe'][i]} | {pe.get('decision', '–')} [{f(hdi[0])}, {f(hdi[1])}] | {th['bf'][i]} | "
            f"{f(mc.get('log10_bf01'), 4)} | {th['mc'][i]} | {mc.get('decision', '–')} | "
            f"{'yes' if m['thesis']['included_in_decision'] else 'no (biased)'} | {cov.get('decision_pe', '–')} / {cov.get('decision_mc', '–')} |"
        )
    agree_pe = sum(
        t["metrics"][k]["thesis"]["parameter_estimation"].get("decision") == th["pe"][i]
        for i, k in enumerate(KEYS)
        if k in t["metrics"]
    )
    agree_mc = sum(
        t["metrics"][k]["thesis"]["model_comparison"].get("decision") == th["mc"][i]
        for i, k in enumerate(KEYS)
        if k in t["metrics"]
    )
    agree_f = sum(
        t["metrics"][k]["likelihood"].get("family") == th["fam"][i]
        for i, k in enumerate(KEYS)
        if k in t["metrics"]
    )
    w(
        f"\nPer-metric agreement with the thesis: PE {agree_pe}/8, MC {agree_mc}/8, likelihood family {agree_f}/8.\n"
    )
    warns = [f"- {k}: {x['text']}" for k, m in t["metrics"].items() for x in m["warnings"]]
    if warns:
        w(
            "<details><summary>Warnings of this test case</summary>\n\n"
            + "\n".join(warns)
            + "\n\n</details>\n"
        )
old = target.read_text() if target.exists() else ""
kept = old[old.index(READING) :] if READING in old else READING + "\n\n(to be written)\n"
target.write_text("\n".join(out) + "\n\n" + kept)
print(f"wrote {target}")
