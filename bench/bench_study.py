"""`bayesval demo` in a fresh process: wall time with its stage breakdown (target ≤ 60 s, 2 cores).

Baselines measured in the same run: the fresh-process start-up (``bayesval --help``), and the same
demo with the analyses and figures in the calling process (``-j 0``) — the ratio is what the worker
pool buys. ``BENCH_STUDY_SAMPLES`` overrides the sample count (default: the study's 1000).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_SECONDS = 60.0


def _bayesval() -> list[str]:
    exe = Path(sys.executable).with_name("bayesval")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "bayesval.cli"]


def main() -> dict:
    out = Path(tempfile.mkdtemp(prefix="bench-study-"))
    try:
        t = time.perf_counter()
        subprocess.run([*_bayesval(), "--help"], check=True, capture_output=True)
        startup = time.perf_counter() - t

        runs = {}
        for label, extra in (("pool", []), ("in_process", ["-j", "0"])):
            cmd = [*_bayesval(), "demo", "--out", str(out / label), *extra]
            if os.environ.get("BENCH_STUDY_SAMPLES"):
                cmd += ["--samples", os.environ["BENCH_STUDY_SAMPLES"]]
            t = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True)
            wall = time.perf_counter() - t
            if proc.returncode != 0:
                raise RuntimeError(
                    f"bayesval demo failed ({proc.returncode}): {proc.stdout[-2000:]}{proc.stderr[-2000:]}"
                )
            doc = json.loads((out / label / "results.json").read_text())
            runs[label] = (wall, doc)
        wall, doc = runs["pool"]
        wall_serial, doc_serial = runs["in_process"]
        stages = doc["run"]["wall_seconds"]
        return {
            "samples": doc["study"]["samples"],
            "wall_seconds": wall,
            "analysis_workers": doc["run"].get("analysis_workers"),
            "startup_seconds_baseline": startup,
            "wall_over_startup": wall / startup,
            "in_process_wall_seconds_baseline": wall_serial,
            "speedup_over_in_process": wall_serial / wall,
            "stages_seconds": {k: stages[k] for k in sorted(stages)},
            "in_process_stages_seconds": {
                k: v for k, v in sorted(doc_serial["run"]["wall_seconds"].items()) if "." not in k
            },
            "target_seconds": TARGET_SECONDS,
            "within_target": wall <= TARGET_SECONDS,
            "decisions": {tc: v["decision"] for tc, v in doc["test_cases"].items()},
            "same_decisions_in_process": all(
                doc_serial["test_cases"][tc]["decision"] == v["decision"]
                for tc, v in doc["test_cases"].items()
            ),
        }
    finally:
        shutil.rmtree(out, ignore_errors=True)


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
