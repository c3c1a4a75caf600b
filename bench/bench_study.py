"""`bayesval demo` in a fresh process: wall time with its stage breakdown, 2 cores.

* the thesis's own study with the default analysis, ``bayesval run thesis_90deg_turn.toml`` (3 test
  cases × 8 metrics, the study the restructuring was timed on): target ≤ 20 s; beside it
  ``bayesval demo --thesis`` (the thesis's rule and priors, whose nuisance priors against their bounds
  cost the quadrature more);
* the default demo, calibration first and then 4 test cases: target ≤ 50 s (the 20 s of the
  validation plus the 30 s the calibration may take).

Baselines measured in the same run, each in a fresh process:

* the fresh-process start-up (``bayesval --help``);
* the same demo with the analyses and figures in the calling process (``-j 0``): what the worker pool
  buys;
* the demo of a baseline revision (default: the last one with the former single-module ``study.py``),
  exported with ``git archive`` and run from its own source tree with this environment's packages.

``BENCH_STUDY_SAMPLES`` overrides the sample count (default: the study's 1000);
``BENCH_STUDY_BASELINE`` the baseline revision (``none``: no baseline). Peak memory is the largest
resident set of one process (``ru_maxrss`` of the children, the forked workers included).
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

TARGET_SECONDS = 20.0
CALIBRATED_TARGET_SECONDS = 50.0
MEMORY_LIMIT_MB = 1536.0
ROOT = Path(__file__).resolve().parents[1]


def _bayesval() -> list[str]:
    exe = Path(sys.executable).with_name("bayesval")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "bayesval.cli"]


def baseline_revision() -> str | None:
    """The parent of the commit that removed ``src/bayesval/study.py`` (None outside a git checkout)."""
    try:
        removed = subprocess.run(["git", "-C", str(ROOT), "log", "-1", "--format=%H", "--diff-filter=D", "--",
                                  "src/bayesval/study.py"], check=True, capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    return f"{removed.strip()}^" if removed.strip() else None


def export(rev: str, where: Path) -> Path:
    """The source tree of ``rev`` under ``where`` (``git archive``); returns its ``src`` folder."""
    archive = where / "baseline.tar"
    subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", "-o", str(archive), rev, "src"],
                   check=True, capture_output=True)
    with tarfile.open(archive) as tar:
        tar.extractall(where / "baseline", filter="data")
    return where / "baseline" / "src"


def run_demo(cmd: list[str], out: Path, extra: tuple[str, ...] = (), env: dict | None = None,
             command: tuple[str, ...] = ("demo",)) -> tuple[float, dict, float]:
    """Wall time [s], results.json and peak resident memory [MB] of one study (``bayesval demo``
    unless ``command`` says otherwise) in a fresh process."""
    cmd = [*cmd, *command, "--out", str(out), *extra]
    if os.environ.get("BENCH_STUDY_SAMPLES"):
        cmd += ["--samples", os.environ["BENCH_STUDY_SAMPLES"]]
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t
    peak = max(before, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss) / 1024.0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}): {proc.stdout[-2000:]}"
                           f"{proc.stderr[-2000:]}")
    return wall, json.loads((out / "results.json").read_text()), peak


def main() -> dict:
    out = Path(tempfile.mkdtemp(prefix="bench-study-"))
    try:
        t = time.perf_counter()
        subprocess.run([*_bayesval(), "--help"], check=True, capture_output=True)
        startup = time.perf_counter() - t
        # the thesis's study with today's default analysis: what the baseline's `demo` was
        thesis = ("run", str(ROOT / "src" / "bayesval" / "studies" / "thesis_90deg_turn.toml"))
        wall, doc, peak = run_demo(_bayesval(), out / "pool", command=thesis)
        wall_serial, doc_serial, _ = run_demo(_bayesval(), out / "in_process", ("-j", "0"), command=thesis)
        thesis_rule_wall, _, _ = run_demo(_bayesval(), out / "thesis_rule", ("--thesis",))
        cal_wall, cal_doc, cal_peak = run_demo(_bayesval(), out / "calibrated")
        stages = doc["run"]["wall_seconds"]
        result = {
            "samples": doc["study"]["samples"],
            "wall_seconds": wall,
            "analysis_workers": doc["run"].get("analysis_workers"),
            "peak_memory_mb": peak,
            "within_memory_limit": peak <= MEMORY_LIMIT_MB,
            "startup_seconds_baseline": startup,
            "in_process_wall_seconds_baseline": wall_serial,
            "speedup_over_in_process": wall_serial / wall,
            "stages_seconds": {k: stages[k] for k in sorted(stages)},
            "target_seconds": TARGET_SECONDS,
            "within_target": wall <= TARGET_SECONDS,
            "decisions": {tc: v["decision"] for tc, v in doc["test_cases"].items()},
            "same_decisions_in_process": all(doc_serial["test_cases"][tc]["decision"] == v["decision"]
                                             for tc, v in doc["test_cases"].items()),
            "thesis_rule_demo_wall_seconds": thesis_rule_wall,   # demo --thesis: the thesis's priors too
            "calibrated_demo": {
                "wall_seconds": cal_wall,
                "peak_memory_mb": cal_peak,
                "stages_seconds": {k: v for k, v in sorted(cal_doc["run"]["wall_seconds"].items())
                                   if "." not in k},
                "target_seconds": CALIBRATED_TARGET_SECONDS,
                "within_target": cal_wall <= CALIBRATED_TARGET_SECONDS,
                "over_thesis_demo": cal_wall / wall,
                "decisions": {tc: v["decision"] for tc, v in cal_doc["test_cases"].items()},
            },
        }
        rev = os.environ.get("BENCH_STUDY_BASELINE") or baseline_revision()
        if rev and rev != "none":
            src = export(rev, out)
            env = {**os.environ, "PYTHONPATH": str(src)}
            baseline_cmd = [sys.executable, "-c", "from bayesval.cli import app; app()"]
            # a first short run compiles the baseline's numba kernels into its tree (this tree's are cached)
            subprocess.run([*baseline_cmd, "demo", "--out", str(out / "warm"), "--samples", "20"], env=env,
                           check=True, capture_output=True)
            base_wall, base_doc, base_peak = run_demo(baseline_cmd, out / "baseline", env=env)
            result.update({
                "baseline_revision": rev,
                "baseline_wall_seconds": base_wall,
                "wall_over_baseline": wall / base_wall,
                "baseline_stages_seconds": {k: v for k, v in sorted(base_doc["run"]["wall_seconds"].items())
                                            if "." not in k},
                "baseline_peak_memory_mb": base_peak,
            })
        return result
    finally:
        shutil.rmtree(out, ignore_errors=True)


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
