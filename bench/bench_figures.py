"""CPU time and PNG size of the report's figures, today's module against the one before the
fixed-layout rewrite (``bench/figures_baseline.py``), in the same run.

The items are those of the default study's report, built without a study run: d of the 3 test
cases × 8 metrics from ``tests/data/demo_d.npz``; a normal posterior of θ_l (4000 draws) with the
HDI of ``tests/data/demo_summary.json``; 30 posterior predictive datasets (d resampled with a
jitter); a KDE of d as the fitted density on 300 points; log10 B01 of the summary; an ε scan over
the analysis's factors; the payload fraction as covariate; synthetic nominal-run time series.

Each module renders every figure of the report in the order the report submits them (per test case
the six grids, then the inputs and the three response figures) in a fresh process, 3 times; the
process CPU time of each call is kept, and per function the minimum over the repetitions of (a)
its first call in the process and (b) its total. Both modules also render the whole set on a
pool of 2 forked workers, as the report does (wall time). ``functional_grid`` is new (no baseline).
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DATA = HERE.parent / "tests" / "data"
REPEATS = 3
#: ε per metric (Table 5.4, the default study)
EPS = {"peak_yaw_rate_tractor": 0.06, "peak_yaw_rate_trailer": 0.06, "peak_lat_acc_tractor": 0.03,
       "peak_lat_acc_trailer": 0.06, "rearward_amplification": 0.03, "rise_time_lat_acc_tractor": 0.03,
       "rise_time_lat_acc_trailer": 0.08, "peak_low_speed_offtracking": 0.06}
EPS_SCAN_FACTORS = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 4.0)
GRIDS = ("d_histograms", "ppc_grid", "posterior_grid", "model_index_grid", "eps_scan_grid", "d_vs_covariate")


def _module(which: str):
    if which == "current":
        from bayesval.report import figures

        return figures
    spec = importlib.util.spec_from_file_location("figures_baseline", HERE / "figures_baseline.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module              # so that pool workers find its functions
    spec.loader.exec_module(module)
    return module


def _runs():
    import xarray as xr

    t = np.linspace(0.0, 20.0, 2001)

    def ds(a: float) -> xr.Dataset:
        s = np.sin(t / 3)
        return xr.Dataset({"ay1": ("time", a * s), "yaw_rate1": ("time", 0.3 * a * s),
                           "yaw_rate2": ("time", 0.28 * a * np.sin(t / 3 - 0.2)),
                           "ay2": ("time", 0.9 * a * np.sin(t / 3 - 0.2)),
                           "articulation": ("time", 0.1 * a * np.sin(t / 3 - 0.1)),
                           "x_front_axle": ("time", 10 * t * np.sin(t / 6)),
                           "y_front_axle": ("time", 10 * t * (1 - np.cos(t / 6))),
                           "x_rear_axle": ("time", 10 * t * np.sin(t / 6 - 0.1)),
                           "y_rear_axle": ("time", 10 * t * (1 - np.cos(t / 6 - 0.1)))}, coords={"time": t})

    return ds(1.0), {tc: ds(1.0 + 0.1 * k) for k, tc in enumerate(("TC1", "TC2", "TC3"), 1)}


def jobs() -> list[tuple[str, str, tuple]]:
    """(function name, job label, arguments) of every figure of the report, in submission order."""
    from scipy import stats

    from bayesval.metrics import LABELS

    z = np.load(DATA / "demo_d.npz")
    summary = json.loads((DATA / "demo_summary.json").read_text())
    rng = np.random.default_rng(20260101)
    out: list[tuple[str, str, tuple]] = []
    for tc, case in summary.items():
        items: dict[str, list] = {g: [] for g in (*GRIDS, "functional_grid")}
        for key, eps in EPS.items():
            d, s, label = z[f"{tc}/{key}"], case["metrics"][key], LABELS[key]
            lo, hi = s["hdi"]
            theta = rng.normal(0.5 * (lo + hi), (hi - lo) / 3.92, 4000)
            pad = 0.05 * np.ptp(d)
            x = np.linspace(max(d.min() - pad, 0.0), d.max() + pad, 300)
            pred = rng.choice(d, (30, d.size)) + rng.normal(0.0, 0.2 * d.std(), (30, d.size))
            lb = s["log10_bf01"]
            items["d_histograms"].append({"label": label, "d": d, "density_x": x,
                                          "density": stats.gaussian_kde(d)(x), "family_name": s["family"]})
            items["ppc_grid"].append({"label": label, "d": d, "predictive": pred, "biased": False,
                                      "p_values": {"mean": 0.5, "sd": 0.4, "max": 0.1}})
            items["posterior_grid"].append({"label": label, "theta": theta, "hdi": (lo, hi), "hdi_prob": 0.95,
                                            "eps": eps, "decision": s["pe_decision"]})
            items["model_index_grid"].append({"label": label, "log10_bf01": lb, "error": 0.01,
                                              "decision": s["mc_decision"]})
            items["eps_scan_grid"].append({"label": label, "eps": eps, "scan": {
                "eps": [f * eps for f in EPS_SCAN_FACTORS], "log10_bf01": [lb * f for f in EPS_SCAN_FACTORS],
                "mc_decision": ["invalid", "inconclusive"] + [s["mc_decision"]] * 5,
                "pe_decision": ["invalid", "invalid"] + [s["pe_decision"]] * 5}})
            items["d_vs_covariate"].append({"label": label, "d": d, "x": z["payload_fraction"], "eps": eps})
            k = int((d <= eps).sum())
            cover = rng.beta(k + 1, d.size - k + 1, 4000)
            items["functional_grid"].append({
                "label": label, "draws": cover, "hdi": tuple(np.quantile(cover, [0.025, 0.975])),
                "h0": (0.95, 1.0), "threshold": 0.95, "decision": s["pe_decision"], "xlabel": "P(d ≤ ε)",
                "reference": rng.beta(k + 1, d.size - k + 2, 4000), "reference_label": "family-averaged"})
        extra = {"model_index_grid": (0.5,), "d_vs_covariate": ("payload_fraction",)}
        for g in GRIDS:
            out.append((g, f"{tc}/{g}", (items[g], *extra.get(g, ()))))
        out.append(("functional_grid", f"{tc}/functional_grid", (items["functional_grid"],)))
    out.append(("uncertain_histograms", "inputs", ({"payload_fraction": z["payload_fraction"]},)))
    ref, runs = _runs()
    for tc, ds in runs.items():
        out.append(("vehicle_responses", f"{tc}/responses", (ref, ds, f"{tc}: abstract vs reference")))
    return out


def _render(which: str) -> dict:
    """In this (fresh) process: every job with ``which`` module; CPU seconds and bytes per job."""
    module = _module(which)
    todo = [j for j in jobs() if hasattr(module, j[0])]
    rows = []
    for name, label, args in todo:
        t0 = time.process_time()
        png = getattr(module, name)(*args)
        rows.append({"function": name, "job": label, "cpu_s": time.process_time() - t0, "bytes": len(png)})
    return {"rows": rows}


def _pool_wall(which: str) -> float:
    """Wall seconds of every job on 2 forked workers, as the report renders them."""
    from bayesval.parallel import local_pool

    module = _module(which)
    todo = [j for j in jobs() if hasattr(module, j[0]) and j[0] != "functional_grid"]
    with local_pool(2) as pool:
        t0 = time.perf_counter()
        futures = [pool.submit(getattr(module, name), *args) for name, _, args in todo]
        for f in futures:
            f.result()
        return time.perf_counter() - t0


def _subprocess(mode: str, which: str) -> dict:
    proc = subprocess.run([sys.executable, __file__, mode, which], capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> dict:
    runs: dict[str, list[dict]] = {"baseline": [], "current": []}
    pool: dict[str, list[float]] = {"baseline": [], "current": []}
    for _ in range(REPEATS):                       # alternate, so both see the same machine load
        for which in runs:
            runs[which].append(_subprocess("--render", which))
            pool[which].append(_subprocess("--pool", which)["wall_s"])
    out: dict = {"repeats": REPEATS, "functions": {}}
    names = dict.fromkeys(r["function"] for r in runs["current"][0]["rows"])
    totals = {w: 0.0 for w in runs}
    for name in names:
        row: dict = {}
        for which, reps in runs.items():
            per = [[r for r in rep["rows"] if r["function"] == name] for rep in reps]
            if not per[0]:
                continue
            row[f"{which}_calls"] = len(per[0])
            row[f"{which}_first_cpu_s"] = min(p[0]["cpu_s"] for p in per)
            row[f"{which}_cpu_s"] = min(sum(r["cpu_s"] for r in p) for p in per)
            row[f"{which}_png_kib"] = sum(r["bytes"] for r in per[0]) / len(per[0]) / 1024
            if name != "functional_grid":
                totals[which] += row[f"{which}_cpu_s"]
        if "baseline_cpu_s" in row:
            row["cpu_ratio"] = row["current_cpu_s"] / row["baseline_cpu_s"]
            row["first_call_ratio"] = row["current_first_cpu_s"] / row["baseline_first_cpu_s"]
            row["png_size_ratio"] = row["current_png_kib"] / row["baseline_png_kib"]
        out["functions"][name] = row
        print(f"{name:22s} " + "  ".join(f"{k} {v:.3g}" for k, v in row.items()), flush=True)
    out["total_cpu_s"] = totals
    out["total_cpu_ratio"] = totals["current"] / totals["baseline"]
    out["pool2_wall_s"] = {w: min(v) for w, v in pool.items()}
    out["pool2_wall_ratio"] = out["pool2_wall_s"]["current"] / out["pool2_wall_s"]["baseline"]
    kib = {w: sum(r["bytes"] for r in runs[w][0]["rows"] if r["function"] != "functional_grid") / 1024
           for w in runs}
    out["total_png_kib"] = kib
    wall = out["pool2_wall_s"]
    print(f"total CPU {totals['baseline']:.2f} s -> {totals['current']:.2f} s "
          f"(x{out['total_cpu_ratio']:.2f}); "
          f"2 workers wall {wall['baseline']:.2f} s -> {wall['current']:.2f} s; "
          f"PNG {kib['baseline']:.0f} KiB -> {kib['current']:.0f} KiB", flush=True)
    return out


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--render":
        print(json.dumps(_render(sys.argv[2])))
    elif len(sys.argv) == 3 and sys.argv[1] == "--pool":
        print(json.dumps({"wall_s": _pool_wall(sys.argv[2])}))
    else:
        print(json.dumps(main(), indent=2, default=float))
