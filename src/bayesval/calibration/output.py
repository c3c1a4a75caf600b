"""Files of a calibration (``bayesval calibrate --out DIR``):

    calibration.json   parameters {NAME: {mean, sd, hdi, identifiable, ...}}, noise, correlation,
                       diagnostics, data, seconds (CalibrationResult.to_dict)
    calibrated.toml    the study with the posterior means in [vehicle] — only when the sampler converged
    trace.png          draws per walker and marginal histograms
    pairs.png          pairwise scatter of the draws (posterior correlations)
    fit-<label>.png    reference vs abstract model (calibrated, and before calibration) per manoeuvre
    calibration.html   one page with all of it
"""

from __future__ import annotations

import html
import json
import os
from pathlib import Path

import numpy as np

from bayesval.calibration.result import CalibrationResult
from bayesval.serialize import jsonable

MAX_POINTS = 1500  # draws shown in the pair plot


def calibrated_toml(result: CalibrationResult, out_dir: Path) -> str:
    """The calibrated study as TOML text (``[vehicle]`` with the posterior means; a relative
    ``file.py:Class`` reference rewritten relative to ``out_dir``)."""
    import tomli_w

    study = result.calibrated_study()
    data = study.spec.model_dump(mode="json", exclude_unset=True)
    data["vehicle"] = {k: float(v) for k, v in study.spec.vehicle.items()}
    ref = data.get("reference", {}).get("model")
    if ref and ref.rpartition(":")[0].endswith(".py"):
        path, _, cls = ref.rpartition(":")
        p = Path(path)
        if not p.is_absolute() and study.base_dir is not None:
            p = study.base_dir / p
        try:
            p = Path(os.path.relpath(p.resolve(), out_dir.resolve()))
        except ValueError:  # another drive
            p = p.resolve()
        data["reference"]["model"] = f"{p.as_posix()}:{cls}"

    def clean(x):
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items() if v is not None}
        if isinstance(x, list):
            return [clean(v) for v in x]
        return x

    means = ", ".join(f"{k} = {v:.6g}" for k, v in result.values().items())
    header = (f"# {study.name}: calibrated by `bayesval calibrate` against its reference model.\n"
              f"# Posterior means in [vehicle]: {means}.\n"
              "# Intervals, diagnostics and identifiability: calibration.json next to this file.\n")
    return header + tomli_w.dumps(clean(data))


# ------------------------------------------------------------------------------------------ figures
def _figures(result: CalibrationResult, out_dir: Path) -> dict[str, Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = {}
    labels = list(result.design.labels)
    theta = result.chains.theta  # (steps, walkers, p)
    p = len(labels)

    fig, axes = plt.subplots(p, 2, figsize=(10, 1.6 * p + 0.6), squeeze=False,
                             gridspec_kw={"width_ratios": [3, 1]})
    for j, label in enumerate(labels):
        axes[j, 0].plot(theta[:, :, j], lw=0.4, alpha=0.6)
        axes[j, 0].set_ylabel(label, fontsize=8)
        axes[j, 1].hist(theta[:, :, j].ravel(), bins=40, color="0.4")
        axes[j, 1].set_yticks([])
    axes[-1, 0].set_xlabel("step (each line a walker)")
    fig.suptitle(f"{result.study.name}: calibration draws (R-hat max "
                 f"{max(s.rhat for s in result.parameters.values()):.4f})", fontsize=10)
    fig.tight_layout()
    paths["trace"] = out_dir / "trace.png"
    fig.savefig(paths["trace"], dpi=90)
    plt.close(fig)

    flat = theta.reshape(-1, p)
    if flat.shape[0] > MAX_POINTS:
        flat = flat[np.linspace(0, flat.shape[0] - 1, MAX_POINTS).astype(int)]
    size = min(1.6 * p + 1, 16)
    fig, axes = plt.subplots(p, p, figsize=(size, size), squeeze=False)
    for i in range(p):
        for j in range(p):
            ax = axes[i, j]
            if j > i:
                ax.axis("off")
                continue
            if i == j:
                ax.hist(flat[:, i], bins=30, color="0.4")
                ax.set_yticks([])
            else:
                ax.plot(flat[:, j], flat[:, i], ".", ms=1, alpha=0.3, color="C0")
                ax.text(0.05, 0.9, f"{result.correlation[i, j]:+.2f}", transform=ax.transAxes, fontsize=7)
            ax.tick_params(labelsize=6)
            if i == p - 1:
                ax.set_xlabel(labels[j], fontsize=7)
            if j == 0 and i > 0:
                ax.set_ylabel(labels[i], fontsize=7)
    fig.tight_layout()
    paths["pairs"] = out_dir / "pairs.png"
    fig.savefig(paths["pairs"], dpi=80)
    plt.close(fig)

    points = result.data.points
    for fs in result.fit_series:
        C, P = fs.reference.shape[:2]
        fig, axes = plt.subplots(C, 1, figsize=(9, 2.0 * C + 0.5), sharex=True, squeeze=False)
        for c, channel in enumerate(result.data.channels):
            ax = axes[c, 0]
            for k in range(P):
                at = ", ".join(f"{n} {v[k]:.3g}" for n, v in points.items())
                ax.plot(fs.t, fs.reference[c, k], color=f"C{k}", lw=1.6, label=f"reference ({at})")
                ax.plot(fs.t, fs.calibrated[c, k], color=f"C{k}", lw=1.0, ls="--", label="calibrated")
                ax.plot(fs.t, fs.start[c, k], color=f"C{k}", lw=0.8, ls=":", label="before calibration")
            ax.set_ylabel(f"{channel} [{result.noise[channel].units}]", fontsize=8)
        axes[0, 0].legend(fontsize=6, ncol=3, loc="best")
        axes[-1, 0].set_xlabel("time [s]")
        fig.suptitle(f"{fs.label}: reference (solid), calibrated (dashed), before calibration (dotted)",
                     fontsize=10)
        fig.tight_layout()
        key = f"fit-{fs.label}"
        paths[key] = out_dir / f"{_safe(key)}.png"
        fig.savefig(paths[key], dpi=90)
        plt.close(fig)
    return paths


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)


# --------------------------------------------------------------------------------------------- html
def _html(result: CalibrationResult, figures: dict[str, Path], toml_written: bool) -> str:
    e = html.escape
    d = jsonable(result.to_dict())
    status = ("converged" if result.converged else "NOT converged — no calibrated.toml written")
    rows = []
    for s in result.parameters.values():
        rows.append(
            f"<tr class='{'' if s.identifiable else 'bad'}'><td>{e(s.label)}</td><td>{e(s.units)}</td>"
            f"<td>{s.start:.5g}</td><td>{s.mean:.5g}</td><td>{s.sd:.3g}</td>"
            f"<td>[{s.hdi[0]:.5g}, {s.hdi[1]:.5g}]</td><td>{s.rhat:.4f}</td><td>{s.ess_bulk:.0f}</td>"
            f"<td>{'yes' if s.identifiable else 'no'}</td><td>{e('; '.join(s.reasons))}</td>"
            f"<td>{e(s.prior)}</td></tr>")
    noise = "".join(
        f"<tr><td>{e(n.channel)}</td><td>{e(n.units)}</td><td>{n.mean:.4g}</td><td>[{n.hdi[0]:.4g}, "
        f"{n.hdi[1]:.4g}]</td><td>{100 * n.rms_rel_start:.3g} %</td>"
        f"<td>{100 * n.rms_rel_calibrated:.3g} %</td>"
        f"<td>{n.lag1_autocorrelation:.2f}</td></tr>" for n in result.noise.values())
    labels = list(result.design.labels)
    corr = "<tr><th></th>" + "".join(f"<th>{e(x)}</th>" for x in labels) + "</tr>" + "".join(
        "<tr><th>" + e(labels[i]) + "</th>" + "".join(
            f"<td style='background: rgba(200,60,60,{abs(result.correlation[i, j]) * 0.6:.2f})'>"
            f"{result.correlation[i, j]:+.2f}</td>" for j in range(len(labels))) + "</tr>"
        for i in range(len(labels)))
    warn = "".join(f"<li>{e(w)}</li>" for w in result.warnings) or "<li>none</li>"
    mans = "".join(f"<li>{e(m['label'])}: {e(json.dumps(m['manoeuvre']))}</li>"
                   for m in d["data"]["manoeuvres"])
    imgs = "".join(f"<h3>{e(k)}</h3><img src='{e(p.name)}' alt='{e(k)}'>" for k, p in figures.items())
    diag = d["diagnostics"]
    return f"""<!doctype html>
<html><head><meta charset="utf-8"><title>Calibration — {e(result.study.name)}</title>
<style>body{{font-family:sans-serif;max-width:1200px;margin:2em auto;}} table{{border-collapse:collapse;}}
td,th{{border:1px solid #ccc;padding:2px 6px;font-size:13px;}} tr.bad td{{background:#fde8e8;}}
img{{max-width:100%;}} .status{{font-size:18px;font-weight:bold;}}</style></head><body>
<h1>Calibration of the abstract model — {e(result.study.name)}</h1>
<p class="status">Sampler: {e(status)}{'' if not toml_written else '; calibrated study: calibrated.toml'}.
Wall time {result.seconds:.1f} s.</p>
<h2>Parameters</h2>
<table><tr><th>parameter</th><th>units</th><th>before</th><th>mean</th><th>sd</th><th>95 % HDI</th>
<th>R-hat</th><th>ESS bulk</th><th>identifiable</th><th>why not</th><th>prior</th></tr>{''.join(rows)}</table>
<h2>Warnings</h2><ul>{warn}</ul>
<h2>Posterior correlation</h2><table>{corr}</table>
<h2>Error scale per channel and fit</h2>
<table><tr><th>channel</th><th>units</th><th>sigma mean</th><th>95 % HDI</th><th>rms residual before</th>
<th>rms residual calibrated</th><th>residual lag-1 autocorrelation</th></tr>{noise}</table>
<h2>Data</h2><p>Reference runs at {e(json.dumps(d['data']['points']))} (quantile levels
{e(str(d['data']['levels']))}); channels {e(', '.join(result.data.channels))}, compared every
{result.design.interval:g} s from the steering onset ({d['data']['points_per_channel']} points per
channel).</p>
<ul>{mans}</ul>
<h2>Diagnostics</h2><p>{e(diag['sampler'])}: {diag['walkers']} walkers × {diag['steps']} steps after
{diag['burn_in_steps']} burn-in steps, acceptance {diag['acceptance_mean']:.2f}
(min {diag['acceptance_min']:.2f}),
R-hat max {diag['rhat_max']:.4f} (limit {diag['rhat_limit']:g}), bulk ESS min {diag['ess_bulk_min']:.0f};
{diag['parameter_sets_evaluated']} parameter sets evaluated. Timings: {e(json.dumps(d['timings']))}.</p>
<h2>Figures</h2>{imgs}
</body></html>
"""


def write_all(result: CalibrationResult, out_dir: Path) -> dict[str, Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"json": out_dir / "calibration.json"}
    paths["json"].write_text(json.dumps(jsonable(result.to_dict()), indent=2), encoding="utf-8")
    stale = out_dir / "calibrated.toml"
    if result.converged:
        stale.write_text(calibrated_toml(result, out_dir), encoding="utf-8")
        paths["toml"] = stale
    elif stale.exists():  # never leave a calibrated study of an earlier run beside a failed one
        stale.unlink()
    figures = _figures(result, out_dir)
    paths.update(figures)
    paths["html"] = out_dir / "calibration.html"
    paths["html"].write_text(_html(result, figures, result.converged), encoding="utf-8")
    return paths
